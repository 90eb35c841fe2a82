#include "hapticrig/sysid/select_structure.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include "hapticrig/common/check.h"

namespace hapticrig::sysid {

void SelectionOptions::Validate() const {
  CheckNonNegative(min_bic_gain, "min_bic_gain", "");
  CheckNonNegative(min_stiction_excess, "min_stiction_excess", "");
  if (!(max_mode_zeta > 0.0) || !std::isfinite(max_mode_zeta)) {
    ThrowInvalid("max_mode_zeta must be positive (a damping ratio; 0.7: a resonance peak), got ",
                 max_mode_zeta);
  }
  if (!(min_rss_reduction >= 0.0 && min_rss_reduction < 1.0)) {
    ThrowInvalid("min_rss_reduction must be in [0, 1) (a relative held-out RSS reduction), got ",
                 min_rss_reduction);
  }
}

namespace {

std::string Num(double x, int precision = 3) {
  std::ostringstream os;
  os.precision(precision);
  os << x;
  return os.str();
}

IdentificationRecord Slice(const IdentificationRecord& r, std::size_t begin, std::size_t end,
                           const char* which) {
  IdentificationRecord s;
  s.time_s.assign(r.time_s.begin() + begin, r.time_s.begin() + end);
  s.position_m.assign(r.position_m.begin() + begin, r.position_m.begin() + end);
  s.force_N.assign(r.force_N.begin() + begin, r.force_N.begin() + end);
  s.delta_m = r.delta_m;
  s.period_s = r.period_s;
  s.max_force_N = r.max_force_N;
  s.description = r.description + " (" + which + " half)";
  return s;
}

// Why a fitted element's parameters say the data does not show it ("" if fine).
std::string AtBound(const FitResult& f, const std::string& element) {
  const char* prefixes[] = {"mode_f_hz is at a bound", "mode_mass_ratio is at a bound",
                            "amp_bw_hz is at a bound", "c_static is at its lower bound"};
  const char* owner[] = {"mode", "mode", "amp_lag", "stiction"};
  for (int i = 0; i < 4; ++i) {
    if (element != owner[i]) continue;
    for (const auto& w : f.summary.warnings) {
      if (w.rfind(prefixes[i], 0) == 0) return w;
    }
  }
  return "";
}

ModelStructure With(ModelStructure s, const std::string& element) {
  if (element == "amp_lag") s.amp_lag = true;
  if (element == "mode") s.mode = true;
  if (element == "stiction") s.stiction = true;
  return s;
}

int ParametersOf(const std::string& element) { return element == "mode" ? 3 : 1; }

}  // namespace

StructureSelection SelectStructure(const std::vector<IdentificationRecord>& records,
                                   const FitOptions& options, const SelectionOptions& so) {
  const auto t0 = std::chrono::steady_clock::now();
  so.Validate();
  options.Validate();
  if (records.empty()) ThrowInvalid("structure selection needs at least one record; run a trial");
  IdentificationRecord fit_rec, held_rec;
  if (records.size() >= 2) {
    fit_rec = records[0];
    held_rec = records[1];
  } else {
    const std::size_t n = records[0].time_s.size();
    fit_rec = Slice(records[0], 0, n / 2, "first");
    held_rec = Slice(records[0], n / 2, n, "second");
  }
  StructureSelection sel;
  sel.criterion =
      "forward selection on a held-out trial: add element E to structure S when "
      "N ln(RSS_S/RSS_S+E) - k_E ln N >= " + Num(so.min_bic_gain) +
      " and 1 - RSS_S+E/RSS_S >= " + Num(so.min_rss_reduction) +
      " (held-out residual sums of squares over N samples, k_E parameters) and its parameters "
      "are inside their ranges (stiction: c_static >= " + Num(1.0 + so.min_stiction_excess) +
      " c; mode: zeta < " + Num(so.max_mode_zeta) + ")";
  FitOptions fo = options;
  fo.compute_covariance = false;
  fo.bootstrap_resamples = 0;

  const auto score = [&](const ModelStructure& s) {
    CandidateScore c;
    c.structure = s;
    FitOptions o = fo;
    o.structure = s;
    const FitResult f = FitRecord(fit_rec, o);
    c.estimate = f.estimate;
    c.elements = f.elements;
    c.fit_rms_counts = f.residual_rms_counts;
    c.fit_warnings = f.summary.warnings;
    FitOptions eo = o;
    eo.delay_s = f.estimate.td_s;
    eo.estimate_delay = false;
    const PredictionResult p = EvaluateOnRecord(held_rec, f.estimate, f.elements, eo);
    c.held_out_rms_counts = p.residual_rms_counts;
    c.held_out_rss_counts2 = p.residual_sum_squares_counts2;
    c.held_out_samples = p.num_samples;
    return std::make_pair(c, f);
  };

  auto [base_score, base_fit] = score(ModelStructure{});
  base_score.accepted = true;
  base_score.verdict = "the rigid mass-damper-Coulomb model (always the start)";
  sel.candidates.push_back(base_score);
  sel.excited_low_hz = base_fit.residual_spectrum.excited_low_hz;
  sel.excited_high_hz = base_fit.residual_spectrum.excited_high_hz;
  FitResult chosen_fit = base_fit;
  CandidateScore current = base_score;
  std::vector<std::string> remaining;
  if (so.try_amp_lag) remaining.emplace_back("amp_lag");
  if (so.try_mode) remaining.emplace_back("mode");
  if (so.try_stiction) remaining.emplace_back("stiction");
  while (!remaining.empty()) {
    int best = -1;
    double best_gain = 0.0;
    std::vector<std::pair<CandidateScore, FitResult>> round;
    for (const auto& e : remaining) {
      auto [c, f] = score(With(current.structure, e));
      const double n = c.held_out_samples;
      c.base = current.structure.Name();
      c.rss_reduction = 1.0 - c.held_out_rss_counts2 / current.held_out_rss_counts2;
      c.bic_gain = n * std::log(current.held_out_rss_counts2 / c.held_out_rss_counts2) -
                   ParametersOf(e) * std::log(n);
      std::string bound = AtBound(f, e);
      if (bound.empty() && e == "mode" && !(f.elements.mode_zeta < so.max_mode_zeta)) {
        bound = "mode_zeta " + Num(f.elements.mode_zeta) + " >= " + Num(so.max_mode_zeta) +
                ": overdamped, no resonance peak (" + Num(f.elements.mode_f_hz) +
                " Hz, handle ratio " + Num(f.elements.mode_mass_ratio) + ")";
      }
      if (bound.empty() && e == "stiction" &&
          f.elements.c_static_N < (1.0 + so.min_stiction_excess) * f.estimate.c_N) {
        bound = "c_static " + Num(f.elements.c_static_N) + " N is within " +
                Num(100.0 * so.min_stiction_excess) + " % of c = " + Num(f.estimate.c_N) +
                " N: no stiction beyond the smoothing of the stick";
      }
      std::string why = e + " over " + c.base + ": held-out RMS " + Num(current.held_out_rms_counts) +
                        " -> " + Num(c.held_out_rms_counts) + " counts (" +
                        Num(100.0 * c.rss_reduction) + " % of RSS), dBIC " + Num(c.bic_gain, 4);
      const bool pass = c.bic_gain >= so.min_bic_gain && c.rss_reduction >= so.min_rss_reduction &&
                        bound.empty() && f.summary.usable;
      if (!f.summary.usable) {
        why += "; fit unusable: " + f.summary.message;
      } else if (!bound.empty()) {
        why += "; " + bound;
      } else if (!pass) {
        why += "; below the criterion";
      }
      c.verdict = why;
      if (pass && c.bic_gain > best_gain) {
        best = static_cast<int>(round.size());
        best_gain = c.bic_gain;
      }
      round.emplace_back(std::move(c), std::move(f));
    }
    for (int i = 0; i < static_cast<int>(round.size()); ++i) {
      round[i].first.accepted = i == best;
      sel.candidates.push_back(round[i].first);
    }
    if (best < 0) {
      for (const auto& [c, f] : round) sel.reasons.push_back("dropped: " + c.verdict);
      break;
    }
    // The element added is the one not in the current structure.
    std::string element;
    for (const auto& e : round[best].first.structure.Elements()) {
      bool in = false;
      for (const auto& x : current.structure.Elements()) in = in || x == e;
      if (!in) element = e;
    }
    sel.reasons.push_back("kept: " + round[best].first.verdict);
    current = round[best].first;
    chosen_fit = round[best].second;
    remaining.erase(std::find(remaining.begin(), remaining.end(), element));
  }
  sel.structure = current.structure;
  sel.residual_peaks = chosen_fit.residual_spectrum.peaks;
  if (sel.structure.rigid()) {
    sel.reasons.insert(sel.reasons.begin(), "structure rigid: no element improves the held-out "
                                            "trial by the criterion");
  }
  const double nyq = 0.5 / (fit_rec.period_s > 0.0 ? fit_rec.period_s
                                                   : (fit_rec.time_s.back() - fit_rec.time_s.front()) /
                                                         (fit_rec.time_s.size() - 1));
  sel.coverage = ("the records excite " + Num(sel.excited_low_hz) + ".." +
                         Num(sel.excited_high_hz) + " Hz: a mode above " + Num(sel.excited_high_hz) +
                         " Hz (Nyquist " + Num(nyq) + " Hz) cannot be seen in them");
  if (sel.excited_high_hz < 0.4 * nyq) {
    sel.warnings.push_back("the excitation stops at " + Num(sel.excited_high_hz) +
                           " Hz, below 0.4 of the Nyquist frequency: excite higher (the default "
                           "high band reaches 0.25/T) to look for modes and lags above it");
  }
  for (const auto& p : sel.residual_peaks) {
    sel.warnings.push_back(
        std::string(p.in_excited_band ? "unexplained resonance: " : "resonance above the band: ") +
        "the residual spectrum of the " + sel.structure.Name() + " fit has a peak at " +
        Num(p.frequency_hz) + " Hz, " + Num(10.0 * std::log10(p.ratio)) + " dB above its floor");
  }
  sel.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sel;
}

}  // namespace hapticrig::sysid
