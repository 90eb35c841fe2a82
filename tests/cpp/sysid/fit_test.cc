// The identification fit (fit.h) on records of an independent reference
// device (reference_mass.h: exact per-sample integration of a mass with
// viscous damping and sticking Coulomb friction), and its handling of bad data.
#include "hapticrig/sysid/fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "hapticrig/excitation/excitation.h"
#include "reference_mass.h"

namespace hapticrig::sysid {
namespace {

using test::ReferenceMassDevice;
using test::ReferenceMassParameters;

// EXPECT that `text` contains `part` (prints the whole text otherwise).
#define EXPECT_CONTAINS(text, part)                                     \
  do {                                                                  \
    const std::string t_ = (text);                                      \
    EXPECT_NE(t_.find(part), std::string::npos) << "message: " << t_;   \
  } while (0)

// The 2-20 Hz chirp alone (no high band, no breakaway cycles): the rigid
// fit's checks below are about the fit, not about the band or the sticks a
// structure needs (select_structure_test, test_identify_stiction.py).
IdentificationRecord Record(const ReferenceMassParameters& p, double duration_s = 10.0) {
  ReferenceMassDevice device(p);
  ExcitationOptions o;
  o.high_band_amplitude_N = 0.0;
  o.breakaway_cycles = 0;
  o.duration_s = duration_s;
  o.taper_s = std::min(0.5, duration_s / 4);
  ExcitationRun run = RunExcitation(device, o);
  return run.records.at(0);
}

std::string ErrorOf(const IdentificationRecord& r, const FitOptions& o = {}) {
  try {
    FitRecord(r, o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

// The reference device is exact, the noise is white: a single 10 s chirp
// gives m, b, c to well within the per-trial spread seen in Table IV.
TEST(FitRecord, RecoversMassDampingAndFrictionOfReferenceDevice) {
  ReferenceMassParameters p;
  p.force_noise_N = 0.005;
  const IdentificationRecord r = Record(p);
  for (Objective obj : {Objective::kL2, Objective::kL1}) {
    FitOptions o;
    o.objective = obj;
    const FitResult f = FitRecord(r, o);
    EXPECT_TRUE(f.summary.usable) << f.summary.BriefReport();
    EXPECT_EQ(f.summary.termination_type, "CONVERGENCE");
    EXPECT_NEAR(f.estimate.m_kg, p.m_kg, 0.005 * p.m_kg) << ToString(obj);
    EXPECT_NEAR(f.estimate.b_Ns_per_m, p.b_Ns_per_m, 0.08 * p.b_Ns_per_m) << ToString(obj);
    EXPECT_NEAR(f.estimate.c_N, p.c_N, 0.02 * p.c_N) << ToString(obj);
    // Quantization alone gives Δ/√12 = 0.289 counts; the force noise adds a little.
    EXPECT_GT(f.residual_rms_counts, 0.25);
    EXPECT_LT(f.residual_rms_counts, 0.5);
    EXPECT_GT(f.fit_percent, 99.0);
    EXPECT_EQ(f.correlation_size, 3);
    EXPECT_GT(f.correlation_condition_number, 1.0);
    EXPECT_TRUE(std::isfinite(f.std_covariance.m_kg));
    EXPECT_EQ(f.covariance_note.rfind("assumes white residuals", 0), 0u);
    EXPECT_TRUE(std::isnan(f.std_bootstrap.m_kg));  // not requested
    // ε sits the margin above the explicit-integration limit c h / (2 m).
    EXPECT_GT(f.epsilon_m_s, 1.5 * f.epsilon_limit_m_s);
    EXPECT_EQ(f.residual_autocorrelation.size(), 20u);
    EXPECT_GT(f.stuck_fraction, 0.0);
    EXPECT_LT(f.stuck_fraction, 0.2);
  }
}

// The warm start alone (equation error) is within 20 % — enough for the
// output-error fit to converge to the right minimum.
TEST(FitRecord, EquationErrorWarmStartIsClose) {
  ReferenceMassParameters p;
  const FitResult f = FitRecord(Record(p));
  EXPECT_NEAR(f.warm_start.m_kg, p.m_kg, 0.2 * p.m_kg);
  EXPECT_NEAR(f.warm_start.b_Ns_per_m, p.b_Ns_per_m, 0.3 * p.b_Ns_per_m);
  EXPECT_NEAR(f.warm_start.c_N, p.c_N, 0.2 * p.c_N);
}

// A 3-sample loop delay is found from the data when asked.
TEST(FitRecord, EstimatesLoopDelay) {
  ReferenceMassParameters p;
  p.delay_samples = 3;
  FitOptions o;
  o.estimate_delay = true;
  o.max_delay_s = 0.008;
  const FitResult f = FitRecord(Record(p), o);
  EXPECT_NEAR(f.estimate.td_s, 0.003, 1e-4);
  EXPECT_NEAR(f.estimate.m_kg, p.m_kg, 0.01 * p.m_kg);
  EXPECT_TRUE(std::isfinite(f.std_covariance.td_s));
  EXPECT_EQ(f.correlation_size, 4);
}

// The segment bootstrap gives a spread of the same order as the covariance
// (here the residuals are nearly white).
TEST(FitRecord, BootstrapOverSegmentsGivesAFiniteSpread) {
  ReferenceMassParameters p;
  FitOptions o;
  o.bootstrap_resamples = 8;
  const FitResult f = FitRecord(Record(p), o);
  EXPECT_EQ(f.bootstrap_resamples, 8);
  EXPECT_GT(f.std_bootstrap.m_kg, 0.2 * f.std_covariance.m_kg);
  EXPECT_LT(f.std_bootstrap.m_kg, 20.0 * f.std_covariance.m_kg);
}

// l1 (SoftLOne, continued to 0.01 counts) is near its exact-l1 limit: the
// last continuation step moves the parameters by well under 1 %.
TEST(FitRecord, L1ContinuationConvergesNearExactL1) {
  ReferenceMassParameters p;
  FitOptions o;
  o.objective = Objective::kL1;
  const FitResult f = FitRecord(Record(p), o);
  EXPECT_LT(f.l1_last_step_change, 0.01);
  EXPECT_GT(f.l1_mean_abs_residual_counts, 0.0);
}

// Encoder glitches are reported as outliers, with advice for l2.
TEST(FitRecord, GlitchesAreCountedAndReported) {
  ReferenceMassParameters p;
  p.glitch_fraction = 0.01;
  const FitResult f = FitRecord(Record(p));
  EXPECT_GT(f.outlier_count, 50);
  bool found = false;
  for (const auto& w : f.summary.warnings) found |= w.find("outliers (encoder glitches?)") != std::string::npos;
  EXPECT_TRUE(found) << f.summary.BriefReport();
}

// --- Bad data: a clear error, never a silently wrong model -------------------

TEST(FitRecordBadData, NaNIsRefusedWithItsIndex) {
  IdentificationRecord r = Record(ReferenceMassParameters{});
  r.position_m[1234] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_CONTAINS(ErrorOf(r), "record position_m[1234] is nan");
  r = Record(ReferenceMassParameters{});
  r.force_N[7] = std::numeric_limits<double>::infinity();
  EXPECT_CONTAINS(ErrorOf(r), "record force_N[7] is inf");
}

TEST(FitRecordBadData, DeviceThatNeverMovesIsRefused) {
  // Friction larger than the excitation: the device stays stuck.
  ReferenceMassParameters p;
  p.c_N = 5.0;
  EXPECT_CONTAINS(ErrorOf(Record(p)), "the device never moved: position spanned 0 counts");
}

TEST(FitRecordBadData, SaturatedForceIsRefused) {
  IdentificationRecord r = Record(ReferenceMassParameters{});
  for (double& f : r.force_N) f = f >= 0 ? 0.2 : -0.2;  // a clipped, square-wave record
  r.max_force_N = 0.2;
  EXPECT_CONTAINS(ErrorOf(r), "the force is saturated in 100 % of the samples");
  EXPECT_CONTAINS(ErrorOf(r), "lower the excitation amplitude");
}

// Without a known limit a two-level force could be a PRBS or a clipped
// actuator: a warning, not an error.
TEST(FitRecordBadData, TwoLevelForceWithoutKnownLimitWarns) {
  IdentificationRecord r = Record(ReferenceMassParameters{});
  for (double& f : r.force_N) f = f >= 0 ? 0.2 : -0.2;
  r.max_force_N = 0.0;
  const std::vector<std::string> w = CheckRecord(r, FitOptions{});
  ASSERT_EQ(w.size(), 1u);
  EXPECT_CONTAINS(w[0], "force sits at its largest magnitude 0.2 N in 100 % of the samples");
}

TEST(FitRecordBadData, PartlySaturatedForceWarns) {
  IdentificationRecord r = Record(ReferenceMassParameters{});
  r.max_force_N = 0.45;
  for (double& f : r.force_N) f = std::clamp(f, -0.45, 0.45);
  const std::vector<std::string> w = CheckRecord(r, FitOptions{});
  ASSERT_EQ(w.size(), 1u);
  EXPECT_CONTAINS(w[0], "force at its limit 0.45 N");
}

TEST(FitRecordBadData, RecordTooShortForTheSegmentsIsRefused) {
  ReferenceMassParameters p;
  const IdentificationRecord r = Record(p, 0.3);
  FitOptions o;
  o.segment_length_s = 0.2;
  EXPECT_CONTAINS(ErrorOf(r, o), "is too short for segment_length_s = 0.2 s");
  EXPECT_CONTAINS(ErrorOf(r, o), "record longer or shorten the segments");
}

TEST(FitRecordBadData, MissingSamplesAreRefused) {
  IdentificationRecord r = Record(ReferenceMassParameters{});
  r.time_s.erase(r.time_s.begin() + 500);
  r.position_m.erase(r.position_m.begin() + 500);
  r.force_N.erase(r.force_N.begin() + 500);
  r.period_s = 0.001;
  EXPECT_CONTAINS(ErrorOf(r), "record is not uniformly sampled: time_s[500]");
}

TEST(FitRecordBadData, BadOptionsNameTheField) {
  const IdentificationRecord r = Record(ReferenceMassParameters{}, 2.0);
  FitOptions o;
  o.substeps = 0;
  EXPECT_CONTAINS(ErrorOf(r, o), "substeps must be in 1..64, got 0");
  o = FitOptions{};
  o.epsilon_margin = 0.5;
  EXPECT_CONTAINS(ErrorOf(r, o), "epsilon_margin must be > 1");
  EXPECT_THROW(ObjectiveFromString("l3"), std::invalid_argument);
}

// A user ε below the stability limit is flagged in the summary.
TEST(FitRecordBadData, EpsilonBelowStabilityLimitWarns) {
  FitOptions o;
  o.friction_epsilon_m_s = 1e-5;
  o.max_num_iterations = 5;
  const FitResult f = FitRecord(Record(ReferenceMassParameters{}, 2.0), o);
  bool found = false;
  for (const auto& w : f.summary.warnings) found |= w.find("below the explicit-integration limit") != std::string::npos;
  EXPECT_TRUE(found) << f.summary.BriefReport();
}

// Held-out evaluation: the true parameters explain a new record as well as a
// fit does; parameters 30 % off do visibly worse.
TEST(EvaluateOnRecord, TrueParametersPredictAHeldOutRecord) {
  ReferenceMassParameters p;
  p.seed = 11;
  const IdentificationRecord r = Record(p);
  const PredictionResult good = EvaluateOnRecord(r, {p.m_kg, p.b_Ns_per_m, p.c_N, 0.0});
  const PredictionResult bad = EvaluateOnRecord(r, {1.3 * p.m_kg, p.b_Ns_per_m, p.c_N, 0.0});
  EXPECT_LT(good.residual_rms_counts, 0.4);
  EXPECT_GT(bad.residual_rms_counts, 3.0 * good.residual_rms_counts);
  EXPECT_GT(good.fit_percent, bad.fit_percent);
}

// An operator's interrupt ends the fit within one Ceres iteration: the hook is
// asked after every iteration, the solve is abandoned the first time it says
// yes, and the fit throws instead of returning a half-converged model (rigid
// and structured fits alike).
TEST(FitRecord, InterruptEndsTheFitWithinOneIteration) {
  const IdentificationRecord r = Record(ReferenceMassParameters{});
  for (const char* structure : {"rigid", "amp_lag"}) {
    int polls = 0;
    FitOptions o;
    o.structure = ModelStructure::FromString(structure);
    o.interrupt_requested = [&polls]() { return ++polls >= 3; };
    EXPECT_THROW(FitRecord(r, o), FitInterrupted) << structure;
    EXPECT_EQ(polls, 3) << structure << ": asked again after it said yes";
  }
  FitOptions never;
  int polls = 0;
  never.interrupt_requested = [&polls]() { return ++polls < 0; };
  const FitResult f = FitRecord(r, never);
  EXPECT_TRUE(f.summary.usable);
  EXPECT_GE(polls, f.summary.iterations);
}

}  // namespace
}  // namespace hapticrig::sysid
