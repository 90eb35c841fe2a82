// Acceptance of the identification on the simulated Phantom (issue 6):
// m = 94 g, b = 0.10 Ns/m, c = 0.11 N with sticking Coulomb friction in the
// plant, 5 mN (1σ, white per sample) actuator force noise the fit is not told
// about, ten 10 s chirp trials through the Device interface. The mean over
// the trials must match the truth within the bounds of the issue:
//   Δ = 52.5 µm: m 0.5 %, b 5 %, c 2 %;   Δ = 1.5 mm: m 1 %, b 10 %, c 4 %;
// and with 1 % of the samples replaced by ±20-count encoder glitches the l1
// fit stays within the same bounds and is closer to the truth than l2.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "hapticrig/device/device_factory.h"
#include "hapticrig/excitation/excitation.h"
#include "hapticrig/sysid/fit.h"

namespace hapticrig::sysid {
namespace {

constexpr double kM = 0.094, kB = 0.10, kC = 0.11;
constexpr int kTrials = 10;

struct Bounds {
  double m, b, c;
};

const std::vector<IdentificationRecord>& Records(const std::string& delta) {
  static std::map<std::string, std::vector<IdentificationRecord>> cache;
  auto it = cache.find(delta);
  if (it != cache.end()) return it->second;
  DeviceOpenOptions open;
  open.calibration_dir = std::string(HAPTICRIG_SOURCE_DIR) + "/calibration";
  auto device = OpenDevice("sim://phantom?m=0.094&b=0.1&c=0.11&delta=" + delta, open);
  ExcitationOptions eo;
  eo.kind = ExcitationKind::kChirp;
  eo.duration_s = 10.0;
  eo.trials = kTrials;
  eo.force_noise_N = 0.005;  // the sim device has no noise option: added here, unrecorded
  // The issue-6 protocol: chirp trials only. The default breakaway cycles
  // (stiction, issue 14) add exact sticks that the rigid l1 fit's smoothed
  // friction reads as ~6 % less b (test_identify_stiction.py covers them).
  eo.breakaway_cycles = 0;
  ExcitationRun run = RunExcitation(*device, eo);
  EXPECT_TRUE(run.summary.usable) << run.summary.BriefReport();
  return cache[delta] = std::move(run.records);
}

std::vector<IdentificationRecord> WithGlitches(std::vector<IdentificationRecord> records) {
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (auto& r : records) {
    for (double& y : r.position_m) {
      if (u(rng) < 0.01) y += (u(rng) < 0.5 ? -20.0 : 20.0) * r.delta_m;
    }
  }
  return records;
}

struct TrialStats {
  double mean_rel[3] = {0, 0, 0};  // (mean θ̂ - θ)/θ
  double rms_rel = 0.0;            // RMS over trials and parameters of (θ̂ - θ)/θ
};

TrialStats FitAll(const std::vector<IdentificationRecord>& records, Objective objective) {
  const double truth[3] = {kM, kB, kC};
  TrialStats s;
  double sq = 0.0;
  FitOptions o;
  o.objective = objective;
  o.compute_covariance = false;
  for (const auto& r : records) {
    const FitResult f = FitRecord(r, o);
    EXPECT_TRUE(f.summary.usable) << f.summary.BriefReport();
    const double est[3] = {f.estimate.m_kg, f.estimate.b_Ns_per_m, f.estimate.c_N};
    for (int i = 0; i < 3; ++i) {
      const double rel = (est[i] - truth[i]) / truth[i];
      s.mean_rel[i] += rel / records.size();
      sq += rel * rel;
    }
  }
  s.rms_rel = std::sqrt(sq / (3.0 * records.size()));
  return s;
}

void Print(const TrialStats& s, const char* what) {
  std::printf("%-28s m %+6.3f %%  b %+6.2f %%  c %+6.2f %%  (RMS per-trial error %.2f %%)\n", what,
              100 * s.mean_rel[0], 100 * s.mean_rel[1], 100 * s.mean_rel[2], 100 * s.rms_rel);
}

void ExpectWithin(const TrialStats& s, const Bounds& b, const char* what) {
  EXPECT_LT(std::abs(s.mean_rel[0]), b.m) << what << ": m mean error " << 100 * s.mean_rel[0] << " %";
  EXPECT_LT(std::abs(s.mean_rel[1]), b.b) << what << ": b mean error " << 100 * s.mean_rel[1] << " %";
  EXPECT_LT(std::abs(s.mean_rel[2]), b.c) << what << ": c mean error " << 100 * s.mean_rel[2] << " %";
  Print(s, what);
}

TEST(IdentificationAcceptance, FineEncoderMeanOverTenTrialsWithinBounds) {
  const auto& records = Records("5.25e-5");
  ExpectWithin(FitAll(records, Objective::kL2), {0.005, 0.05, 0.02}, "delta 52.5 um, l2");
  ExpectWithin(FitAll(records, Objective::kL1), {0.005, 0.05, 0.02}, "delta 52.5 um, l1");
}

TEST(IdentificationAcceptance, CoarseEncoderMeanOverTenTrialsWithinBounds) {
  const auto& records = Records("1.5e-3");
  ExpectWithin(FitAll(records, Objective::kL2), {0.01, 0.10, 0.04}, "delta 1.5 mm, l2");
  ExpectWithin(FitAll(records, Objective::kL1), {0.01, 0.10, 0.04}, "delta 1.5 mm, l1");
}

TEST(IdentificationAcceptance, L1ResistsEncoderGlitchesAndBeatsL2) {
  const auto glitched = WithGlitches(Records("5.25e-5"));
  const TrialStats l2 = FitAll(glitched, Objective::kL2);
  const TrialStats l1 = FitAll(glitched, Objective::kL1);
  Print(l2, "52.5 um + 1 % glitches, l2");
  ExpectWithin(l1, {0.005, 0.05, 0.02}, "52.5 um + 1 % glitches, l1");
  EXPECT_LT(l1.rms_rel, l2.rms_rel) << "l1 should be closer to the truth than l2 with glitches";
}

}  // namespace
}  // namespace hapticrig::sysid
