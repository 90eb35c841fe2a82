#include "hapticrig/sysid/fit.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "fit_internal.h"
#include "hapticrig/common/check.h"
#include "hapticrig/sysid/output_error_model.h"
#include "hapticrig/sysid/signal_tools.h"

namespace hapticrig::sysid {

const char* ToString(Objective objective) noexcept {
  switch (objective) {
    case Objective::kL2: return "l2";
    case Objective::kL1: return "l1";
  }
  return "unknown";
}

Objective ObjectiveFromString(const std::string& name) {
  if (name == "l2") return Objective::kL2;
  if (name == "l1") return Objective::kL1;
  ThrowInvalid("objective must be \"l2\" or \"l1\", got \"", name, "\"");
}

void FitOptions::Validate() const {
  CheckNonNegative(segment_length_s, "segment_length_s", "s");
  CheckPositive(segment_travel_counts, "segment_travel_counts", "counts");
  if (substeps < 1 || substeps > 64) {
    ThrowInvalid("substeps must be in 1..64, got ", substeps);
  }
  CheckNonNegative(friction_epsilon_m_s, "friction_epsilon_m_s", "m/s");
  if (!(epsilon_margin > 1.0) || !std::isfinite(epsilon_margin)) {
    ThrowInvalid("epsilon_margin must be > 1 (ε above the stability limit c h/(2m)), got ",
                 epsilon_margin);
  }
  CheckPositive(l1_scale_counts, "l1_scale_counts", "counts");
  CheckNonNegative(l1_refine_scale_counts, "l1_refine_scale_counts", "counts");
  CheckPositive(unquantized_scale_m, "unquantized_scale_m", "m");
  CheckNonNegative(warm_start_min_speed_m_s, "warm_start_min_speed_m_s", "m/s");
  CheckNonNegative(delay_s, "delay_s", "s");
  CheckNonNegative(max_delay_s, "max_delay_s", "s");
  if (max_num_iterations < 1) ThrowInvalid("max_num_iterations must be >= 1, got ", max_num_iterations);
  CheckPositive(function_tolerance, "function_tolerance", "");
  CheckPositive(parameter_tolerance, "parameter_tolerance", "");
  if (bootstrap_resamples < 0) {
    ThrowInvalid("bootstrap_resamples must be >= 0, got ", bootstrap_resamples);
  }
  if (bootstrap_resamples == 1) {
    ThrowInvalid("bootstrap_resamples must be 0 (off) or >= 2 to give a spread, got 1");
  }
  if (bootstrap_max_iterations < 1) {
    ThrowInvalid("bootstrap_max_iterations must be >= 1, got ", bootstrap_max_iterations);
  }
  if (num_threads < 1) ThrowInvalid("num_threads must be >= 1, got ", num_threads);
  if (autocorrelation_lags < 0) {
    ThrowInvalid("autocorrelation_lags must be >= 0, got ", autocorrelation_lags);
  }
  if (!(saturation_error_fraction > 0.0 && saturation_error_fraction <= 1.0)) {
    ThrowInvalid("saturation_error_fraction must be in (0, 1], got ", saturation_error_fraction);
  }
  if (spectrum_nfft < 64 || (spectrum_nfft & (spectrum_nfft - 1)) != 0) {
    ThrowInvalid("spectrum_nfft must be a power of 2 >= 64 (the residual spectrum's window), got ",
                 spectrum_nfft);
  }
  if (!(spectrum_peak_factor > 1.0) || !std::isfinite(spectrum_peak_factor)) {
    ThrowInvalid("spectrum_peak_factor must be > 1 (a peak's PSD over its local median), got ",
                 spectrum_peak_factor);
  }
  if (!(stribeck_factor > 0.0) || !std::isfinite(stribeck_factor)) {
    ThrowInvalid("stribeck_factor must be positive (v_s = stribeck_factor * epsilon), got ",
                 stribeck_factor);
  }
  CheckNonNegative(element_start.mode_f_hz, "element_start.mode_f_hz", "Hz");
  CheckNonNegative(element_start.mode_zeta, "element_start.mode_zeta", "");
  if (!(element_start.mode_mass_ratio >= 0.0 && element_start.mode_mass_ratio < 1.0)) {
    ThrowInvalid("element_start.mode_mass_ratio must be in [0, 1) (0: warm start), got ",
                 element_start.mode_mass_ratio);
  }
  CheckNonNegative(element_start.amp_bw_hz, "element_start.amp_bw_hz", "Hz");
  CheckNonNegative(element_start.c_static_N, "element_start.c_static_N", "N");
  if (!(saturation_warn_fraction > 0.0 && saturation_warn_fraction <= saturation_error_fraction)) {
    ThrowInvalid("saturation_warn_fraction must be in (0, saturation_error_fraction], got ",
                 saturation_warn_fraction);
  }
}

std::string FitSummary::BriefReport() const {
  std::ostringstream os;
  os.precision(4);
  os << (usable ? "usable" : "UNUSABLE") << ", " << termination_type << ", " << iterations
     << " iterations, cost " << initial_cost << " -> " << final_cost << ", " << fit_seconds * 1e3
     << " ms";
  if (!warnings.empty()) os << ", " << warnings.size() << " warning(s)";
  if (!usable) os << ": " << message;
  return os.str();
}

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

using detail::InterruptCallback;
using detail::Layout;
using detail::ColumnStd;
using detail::ResampleSegments;

double RecordPeriod(const IdentificationRecord& r) {
  if (r.period_s > 0.0) return r.period_s;
  const std::size_t n = r.time_s.size();
  return (r.time_s[n - 1] - r.time_s[0]) / static_cast<double>(n - 1);
}

}  // namespace

Layout detail::CheckAndLayout(const IdentificationRecord& r, const FitOptions& o,
                              std::vector<std::string>* warnings) {
  o.Validate();
  const std::size_t n = r.time_s.size();
  if (r.position_m.size() != n || r.force_N.size() != n) {
    ThrowInvalid("record columns differ in length: time_s has ", n, ", position_m ",
                 r.position_m.size(), ", force_N ", r.force_N.size(),
                 " samples; record one position and one force per tick");
  }
  if (n < 20) {
    ThrowInvalid("record has only ", n, " samples; the fit needs at least 2 shooting segments "
                 "(of at least 5 samples each): record longer");
  }
  CheckNonNegative(r.delta_m, "record delta_m", "m");
  CheckNonNegative(r.max_force_N, "record max_force_N", "N");
  if (r.period_s != 0.0) CheckPositive(r.period_s, "record period_s", "s");
  const char* names[3] = {"time_s", "position_m", "force_N"};
  const std::vector<double>* cols[3] = {&r.time_s, &r.position_m, &r.force_N};
  for (int c = 0; c < 3; ++c) {
    for (std::size_t k = 0; k < n; ++k) {
      if (!std::isfinite((*cols[c])[k])) {
        ThrowInvalid("record ", names[c], "[", k, "] is ", (*cols[c])[k],
                     "; the fit needs finite samples: drop or re-record the trial");
      }
    }
  }
  Layout L;
  L.period_s = RecordPeriod(r);
  if (!(L.period_s > 0.0)) ThrowInvalid("record time_s does not increase (period ", L.period_s, " s)");
  for (std::size_t k = 1; k < n; ++k) {
    const double dt = r.time_s[k] - r.time_s[k - 1];
    if (std::abs(dt - L.period_s) > 0.01 * L.period_s) {
      ThrowInvalid("record is not uniformly sampled: time_s[", k, "] - time_s[", k - 1, "] = ", dt,
                   " s, expected ", L.period_s,
                   " s; the fit needs every tick (missed samples cannot be fitted)");
    }
  }
  L.unit_m = r.delta_m > 0.0 ? r.delta_m : o.unquantized_scale_m;

  // Never moves.
  const auto [pmin, pmax] = std::minmax_element(r.position_m.begin(), r.position_m.end());
  const double span_units = (*pmax - *pmin) / L.unit_m;
  const double min_span = 3.0;
  if (!(span_units >= min_span)) {
    ThrowInvalid("the device never moved: position spanned ", span_units,
                 r.delta_m > 0.0 ? " counts" : " units", " over the record (need >= ", min_span,
                 "); raise the excitation amplitude above the Coulomb friction or check that "
                 "the device is free and powered");
  }

  // Saturation: at the known limit, or pinned at the record's largest |F|.
  double limit = r.max_force_N;
  bool limit_known = limit > 0.0;
  if (!limit_known) {
    for (double f : r.force_N) limit = std::max(limit, std::abs(f));
  }
  if (limit > 0.0) {
    std::size_t at = 0;
    for (double f : r.force_N) at += std::abs(f) >= limit * (1.0 - 1e-6) ? 1 : 0;
    L.saturation_fraction = static_cast<double>(at) / static_cast<double>(n);
    if (L.saturation_fraction > o.saturation_error_fraction && limit_known) {
      ThrowInvalid("the force is saturated in ", 100.0 * L.saturation_fraction,
                   " % of the samples (at ", limit, " N", limit_known ? ", the device limit" : "",
                   "); the saturated force carries no information about m and b: lower the "
                   "excitation amplitude");
    }
    if (L.saturation_fraction > o.saturation_warn_fraction && warnings != nullptr) {
      std::ostringstream os;
      os.precision(3);
      if (limit_known) {
        os << "force at its limit " << limit << " N in " << 100.0 * L.saturation_fraction
           << " % of the samples; lower the amplitude for a better-conditioned fit";
      } else {
        // No known limit: a two-level input (PRBS) looks the same as clipping.
        os << "force sits at its largest magnitude " << limit << " N in "
           << 100.0 * L.saturation_fraction
           << " % of the samples: if the actuator saturated there, set the record's "
              "max_force_N (the fit is then refused) or lower the amplitude";
      }
      warnings->push_back(os.str());
    }
  }

  double seg_s = o.segment_length_s;
  if (seg_s <= 0.0) {
    seg_s = 0.1;
    if (r.delta_m > 0.0) {
      const std::vector<double> ym = MedianFilter(r.position_m, 2);
      const int lag = 10;
      double v2 = 0.0;
      int cnt = 0;
      for (std::size_t k = lag; k + lag < n; ++k) {
        const double v = (ym[k + lag] - ym[k - lag]) / (2.0 * lag * L.period_s);
        v2 += v * v;
        ++cnt;
      }
      const double v_rms = cnt > 0 ? std::sqrt(v2 / cnt) : 0.0;
      if (v_rms > 0.0) seg_s = std::clamp(o.segment_travel_counts * r.delta_m / v_rms, 0.1, 1.0);
    }
  }
  L.length = static_cast<int>(std::lround(seg_s / L.period_s));
  if (L.length < 5) {
    ThrowInvalid("segment_length_s = ", seg_s, " s is only ", L.length,
                 " samples of T = ", L.period_s, " s; use at least 5 samples per segment");
  }
  const double tau_max = o.estimate_delay ? o.max_delay_s / L.period_s : o.delay_s / L.period_s;
  L.max_delay_samples = static_cast<int>(std::floor(tau_max + 1e-9));
  L.first = L.max_delay_samples + 1;
  L.num_segments = (static_cast<int>(n) - L.first) / L.length;
  if (L.num_segments < 2) {
    ThrowInvalid("record of ", n, " samples (", static_cast<double>(n) * L.period_s,
                 " s) is too short for segment_length_s = ", seg_s,
                 " s: the fit needs at least 2 segments; record longer or shorten the segments");
  }
  return L;
}

namespace {
using detail::CheckAndLayout;

// ---------------------------------------------------------------------------
// Residual functor: one shooting segment.
struct SegmentResidual {
  const double* y;      // measured positions [m], whole record
  const double* force;  // commanded forces [N], whole record
  int k0;
  int length;
  int substeps;
  double period_s;
  double epsilon;
  double inv_unit;      // 1/Δ
  double weight;        // sqrt of the bootstrap multiplicity
  double l1_scale;      // 0: l2; > 0: SoftLOne scale [counts]
  double fixed_tau;     // τ [samples] when it is not a parameter

  // r = (y - x̂)/Δ; for l1, r̃ = r sqrt(2 / (1 + sqrt(1 + r²/s²))), so that
  // r̃² = 2 s² (sqrt(1 + r²/s²) - 1), the SoftLOne loss of this one sample
  // (smooth at r = 0), and Σ r̃² is minimised by plain least squares.
  template <typename T>
  void Residuals(const T* theta, const T& tau, const T* state, T* residual) const {
    SimulateSegment(theta, tau, state, force, k0, length, substeps, period_s, epsilon, residual);
    for (int i = 0; i < length; ++i) {
      T r = (T(y[k0 + i]) - residual[i]) * inv_unit;
      if (l1_scale > 0.0) {
        using std::sqrt;
        const T q = r / l1_scale;
        r = r * sqrt(T(2.0) / (T(1.0) + sqrt(T(1.0) + q * q)));
      }
      residual[i] = weight * r;
    }
  }
};

// τ estimated: parameter blocks (θ, τ, state).
struct SegmentResidualWithDelay : SegmentResidual {
  template <typename T>
  bool operator()(const T* theta, const T* tau, const T* state, T* residual) const {
    Residuals(theta, tau[0], state, residual);
    return true;
  }
};

// τ known: parameter blocks (θ, state); smaller Jets.
struct SegmentResidualKnownDelay : SegmentResidual {
  template <typename T>
  bool operator()(const T* theta, const T* state, T* residual) const {
    Residuals(theta, T(fixed_tau), state, residual);
    return true;
  }
};

// ---------------------------------------------------------------------------
// Warm start: equation error on smoothed signals.
struct WarmStart {
  double m = 0.0, b = 0.0, c = 0.0;
  int delay_samples = 0;
  std::vector<double> x_smooth;  // smoothed position [m]
  std::vector<double> v_smooth;  // smoothed velocity [m/s]
};

WarmStart EquationErrorFit(const IdentificationRecord& r, const FitOptions& o, const Layout& L) {
  const int n = static_cast<int>(r.time_s.size());
  const double T = L.period_s;
  const std::vector<double> ym = MedianFilter(r.position_m, 2);
  // Smoothing width: several encoder steps at the RMS speed, 3..25 samples.
  double v2 = 0.0;
  int cnt = 0;
  const int lag = 10;
  for (int k = lag; k + lag < n; ++k) {
    const double v = (ym[k + lag] - ym[k - lag]) / (2.0 * lag * T);
    v2 += v * v;
    ++cnt;
  }
  const double v_rms = cnt > 0 ? std::sqrt(v2 / cnt) : 0.0;
  double sigma = 3.0;
  if (r.delta_m > 0.0 && v_rms > 0.0) sigma = std::clamp(2.0 * r.delta_m / (v_rms * T), 3.0, 25.0);
  WarmStart w;
  w.x_smooth = GaussianSmooth(ym, sigma);
  w.v_smooth.assign(n, 0.0);
  std::vector<double> acc(n, 0.0);
  for (int k = 1; k + 1 < n; ++k) {
    w.v_smooth[k] = (w.x_smooth[k + 1] - w.x_smooth[k - 1]) / (2.0 * T);
    acc[k] = (w.x_smooth[k + 1] - 2.0 * w.x_smooth[k] + w.x_smooth[k - 1]) / (T * T);
  }
  w.v_smooth[0] = w.v_smooth[1];
  w.v_smooth[n - 1] = w.v_smooth[n - 2];
  // The second difference at k spans [t_{k-1}, t_{k+1}]: the force there is
  // the mean of F_{k-1} and F_k (ZOH), delayed by d samples.
  const std::vector<double> f_smooth = GaussianSmooth(r.force_N, sigma);
  double vs2 = 0.0;
  for (double v : w.v_smooth) vs2 += v * v;
  const double vs_rms = std::sqrt(vs2 / n);
  const double v_min =
      o.warm_start_min_speed_m_s > 0.0 ? o.warm_start_min_speed_m_s : 0.15 * vs_rms;
  const int edge = static_cast<int>(std::ceil(4.0 * sigma)) + 2;
  const int d_max = o.estimate_delay ? L.max_delay_samples
                                     : static_cast<int>(std::lround(o.delay_s / T));
  const int d_min = o.estimate_delay ? 0 : d_max;
  double best = std::numeric_limits<double>::infinity();
  for (int d = d_min; d <= d_max; ++d) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    double ff = 0.0;
    int used = 0;
    for (int k = std::max(edge, d + 1); k < n - edge; ++k) {
      const double v = w.v_smooth[k];
      if (std::abs(v) < v_min) continue;
      const Eigen::Vector3d phi(acc[k], v, v > 0.0 ? 1.0 : -1.0);
      const double f = 0.5 * (f_smooth[k - 1 - d] + f_smooth[k - d]);
      A += phi * phi.transpose();
      rhs += phi * f;
      ff += f * f;
      ++used;
    }
    if (used < 30) {
      ThrowInvalid("only ", used, " samples move faster than ", v_min,
                   " m/s: the device barely moves; raise the excitation amplitude");
    }
    const Eigen::Vector3d th = A.ldlt().solve(rhs);
    const double sse = ff - 2.0 * th.dot(rhs) + th.dot(A * th);
    if (sse < best) {
      best = sse;
      w.m = th[0];
      w.b = th[1];
      w.c = th[2];
      w.delay_samples = d;
    }
  }
  return w;
}

double EpsilonLimit(double c, double m, double h) { return c * h / (2.0 * m); }

struct Segments {
  std::vector<int> k0;
  std::vector<double> states;  // 2 per segment
};

Segments InitialSegments(const Layout& L, const WarmStart& w) {
  Segments s;
  for (int i = 0; i < L.num_segments; ++i) {
    const int k0 = L.first + i * L.length;
    s.k0.push_back(k0);
    s.states.push_back(w.x_smooth[k0]);
    s.states.push_back(w.v_smooth[k0]);
  }
  return s;
}

struct SolveSetup {
  const IdentificationRecord* record;
  const Layout* layout;
  int substeps;
  double epsilon;
  double l1_scale;  // 0: l2
  bool estimate_delay;
  double tau_upper;
};

// Adds the segments (with multiplicities) to a problem and solves.
ceres::Solver::Summary Solve(const SolveSetup& s, const std::vector<int>& seg_index,
                             const std::vector<int>& multiplicity, double* theta, double* tau,
                             std::vector<double>* states, bool states_only, int max_iterations,
                             const FitOptions& o, std::unique_ptr<ceres::Problem>* keep) {
  ceres::Problem::Options po;
  auto problem = std::make_unique<ceres::Problem>(po);
  const Layout& L = *s.layout;
  for (std::size_t j = 0; j < seg_index.size(); ++j) {
    const int i = seg_index[j];
    const SegmentResidual base{s.record->position_m.data(),
                               s.record->force_N.data(),
                               L.first + i * L.length,
                               L.length,
                               s.substeps,
                               L.period_s,
                               s.epsilon,
                               1.0 / L.unit_m,
                               std::sqrt(static_cast<double>(multiplicity[j])),
                               s.l1_scale,
                               *tau};
    double* state = states->data() + 2 * i;
    if (s.estimate_delay) {
      auto* cost = new ceres::AutoDiffCostFunction<SegmentResidualWithDelay, ceres::DYNAMIC, 3, 1, 2>(
          new SegmentResidualWithDelay{base}, L.length);
      problem->AddResidualBlock(cost, nullptr, theta, tau, state);
    } else {
      auto* cost = new ceres::AutoDiffCostFunction<SegmentResidualKnownDelay, ceres::DYNAMIC, 3, 2>(
          new SegmentResidualKnownDelay{base}, L.length);
      problem->AddResidualBlock(cost, nullptr, theta, state);
    }
  }
  problem->SetParameterLowerBound(theta, 0, 1e-9);
  problem->SetParameterLowerBound(theta, 1, 0.0);
  problem->SetParameterLowerBound(theta, 2, 0.0);
  if (states_only) {
    problem->SetParameterBlockConstant(theta);
    if (s.estimate_delay) problem->SetParameterBlockConstant(tau);
  } else if (s.estimate_delay) {
    problem->SetParameterLowerBound(tau, 0, 0.0);
    problem->SetParameterUpperBound(tau, 0, s.tau_upper);
  }
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = max_iterations;
  so.function_tolerance = o.function_tolerance;
  so.parameter_tolerance = o.parameter_tolerance;
  so.gradient_tolerance = 1e-12;
  so.num_threads = o.num_threads;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  InterruptCallback interrupt(o);
  interrupt.Install(&so);
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem.get(), &summary);
  interrupt.ThrowIfAborted();
  if (keep != nullptr) *keep = std::move(problem);
  return summary;
}

struct Prediction {
  std::vector<double> x;  // whole record, NaN outside segments
  std::vector<double> v;
};

Prediction Predict(const IdentificationRecord& r, const Layout& L, const double* theta, double tau,
                   const std::vector<double>& states, int substeps, double eps) {
  const std::size_t n = r.time_s.size();
  Prediction p;
  p.x.assign(n, kNaN);
  p.v.assign(n, kNaN);
  for (int i = 0; i < L.num_segments; ++i) {
    const int k0 = L.first + i * L.length;
    SimulateSegment<double>(theta, tau, states.data() + 2 * i, r.force_N.data(), k0, L.length,
                            substeps, L.period_s, eps, p.x.data() + k0, p.v.data() + k0);
  }
  return p;
}

struct ResidualStats {
  double rms = 0.0, mean_abs = 0.0, fit_percent = 0.0;
  int count = 0;
};

ResidualStats Stats(const IdentificationRecord& r, const Layout& L, const Prediction& p) {
  ResidualStats s;
  double sum_y = 0.0;
  for (std::size_t k = 0; k < p.x.size(); ++k) {
    if (std::isnan(p.x[k])) continue;
    sum_y += r.position_m[k];
    ++s.count;
  }
  const double mean_y = sum_y / s.count;
  double se = 0.0, sy = 0.0, sa = 0.0;
  for (std::size_t k = 0; k < p.x.size(); ++k) {
    if (std::isnan(p.x[k])) continue;
    const double e = r.position_m[k] - p.x[k];
    se += e * e;
    sa += std::abs(e);
    sy += (r.position_m[k] - mean_y) * (r.position_m[k] - mean_y);
  }
  s.rms = std::sqrt(se / s.count) / L.unit_m;
  s.mean_abs = sa / s.count / L.unit_m;
  s.fit_percent = sy > 0.0 ? 100.0 * (1.0 - std::sqrt(se / sy)) : 0.0;
  return s;
}

PhysicalParameters ToPhysical(const double* theta, double tau, double T) {
  return PhysicalParameters{theta[0], theta[1], theta[2], tau * T};
}

}  // namespace

std::string detail::Percent(double x) {
  std::ostringstream os;
  os.precision(3);
  os << 100.0 * x << " %";
  return os.str();
}

ceres::CallbackReturnType detail::InterruptCallback::operator()(const ceres::IterationSummary&) {
  aborted_ = aborted_ || options_.interrupt_requested();
  return aborted_ ? ceres::SOLVER_ABORT : ceres::SOLVER_CONTINUE;
}

void detail::ResampleSegments(int num_segments, std::mt19937_64* rng, std::vector<int>* idx,
                              std::vector<int>* mult) {
  std::uniform_int_distribution<int> pick(0, num_segments - 1);
  std::vector<int> count(num_segments, 0);
  for (int i = 0; i < num_segments; ++i) ++count[pick(*rng)];
  idx->clear();
  mult->clear();
  for (int i = 0; i < num_segments; ++i) {
    if (count[i] > 0) {
      idx->push_back(i);
      mult->push_back(count[i]);
    }
  }
}

void detail::InterruptCallback::Install(ceres::Solver::Options* so) {
  if (options_.interrupt_requested) so->callbacks.push_back(this);
}

void detail::InterruptCallback::ThrowIfAborted() const {
  if (aborted_) throw FitInterrupted();
}

namespace {
using detail::Percent;
}  // namespace

void detail::AnalyseResidualSpectrum(const IdentificationRecord& record, const Layout& L,
                                     const std::vector<double>& predicted, const FitOptions& o,
                                     FitResult* out) {
  // The fitted samples are contiguous (segments follow each other from L.first).
  const int first = L.first, count = L.num_segments * L.length;
  ResidualSpectrum& rs = out->residual_spectrum;
  if (count < o.spectrum_nfft) {
    out->summary.warnings.push_back("record shorter than spectrum_nfft = " +
                                    std::to_string(o.spectrum_nfft) +
                                    " samples: no residual spectrum");
    return;
  }
  std::vector<double> res(count), force(count);
  for (int i = 0; i < count; ++i) {
    res[i] = (record.position_m[first + i] - predicted[first + i]) / L.unit_m;
    force[i] = record.force_N[first + i];
  }
  const CrossSpectra sp = WelchSpectra(force, res, o.spectrum_nfft, L.period_s);
  rs.frequency_hz = sp.frequency_hz;
  rs.psd_counts2_per_hz = sp.syy;
  const auto band = ExcitedBand(sp.frequency_hz, sp.sxx, 1e-3);
  rs.excited_low_hz = band.first;
  rs.excited_high_hz = band.second;
  const double nyquist = 0.5 / L.period_s;
  const double f_min = std::max(4.0 / (o.spectrum_nfft * L.period_s), 0.5 * band.first);
  const auto peaks = SpectrumPeaks(sp.frequency_hz, sp.syy, o.spectrum_peak_factor, f_min,
                                   0.95 * nyquist);
  for (const auto& [i, ratio] : peaks) {
    SpectralPeak p;
    p.frequency_hz = sp.frequency_hz[i];
    p.ratio = ratio;
    p.in_excited_band = p.frequency_hz >= band.first && p.frequency_hz <= band.second;
    rs.peaks.push_back(p);
    std::ostringstream os;
    os.precision(3);
    os << "residual spectrum peak at " << p.frequency_hz << " Hz, " << 10.0 * std::log10(ratio)
       << " dB above its neighbourhood: ";
    if (p.in_excited_band) {
      os << "the " << out->structure.Name()
         << " structure leaves a resonance unexplained (a mode not in the model?)";
    } else {
      os << "above the excited band (" << band.first << ".." << band.second
         << " Hz): a resonance the excitation does not reach; excite up to it";
    }
    out->summary.warnings.push_back(os.str());
  }
}

std::vector<std::string> CheckRecord(const IdentificationRecord& record, const FitOptions& options) {
  std::vector<std::string> warnings;
  CheckAndLayout(record, options, &warnings);
  return warnings;
}

namespace {

// ---------------------------------------------------------------------------
// FitRecord, stage by stage. The stages share one FitState and fill the
// FitResult in order: 1 warm start, 2 friction smoothing ε, 3 solve,
// 4 residual diagnostics, 5 covariance, 6 bootstrap, 7 verdict.

struct FitState {
  FitState(const IdentificationRecord& r, const Layout& layout, const FitOptions& options)
      : record(r), L(layout), o(options), T(layout.period_s), h(layout.period_s / options.substeps) {}
  const IdentificationRecord& record;
  const Layout& L;
  const FitOptions& o;
  const double T;  // sample period [s]
  const double h;  // integration substep [s]
  double f_rms = 0.0;
  double theta[3] = {0.0, 0.0, 0.0};  // m, b, c
  double tau = 0.0;                    // delay [samples]
  double tau_upper = 0.0;
  bool auto_eps = true;
  double eps = 0.0;                    // friction smoothing [m/s]
  WarmStart warm;
  Segments seg;
  SolveSetup setup{};
  ceres::Solver::Summary cs;           // the last solve
  std::unique_ptr<ceres::Problem> problem;
};

// 1. Warm start: equation error on smoothed signals.
void StartFromEquationError(FitState& st, FitResult* out) {
  const IdentificationRecord& record = st.record;
  const FitOptions& o = st.o;
  const double T = st.T;
  std::vector<std::string>& warnings = out->summary.warnings;
  st.warm = EquationErrorFit(record, o, st.L);
  const WarmStart& w = st.warm;
  out->warm_start = PhysicalParameters{w.m, w.b, w.c, w.delay_samples * T};
  double f2 = 0.0;
  for (double f : record.force_N) f2 += f * f;
  st.f_rms = std::sqrt(f2 / static_cast<double>(record.force_N.size()));
  double* theta = st.theta;
  theta[0] = w.m;
  theta[1] = std::max(w.b, 0.0);
  theta[2] = std::max(w.c, 0.0);
  if (!(theta[0] > 0.0)) {
    // Equation error can fail on very coarse data; start from the force/acceleration ratio.
    double a2 = 0.0;
    int cnt = 0;
    for (std::size_t k = 1; k + 1 < w.x_smooth.size(); ++k) {
      const double a = (w.x_smooth[k + 1] - 2.0 * w.x_smooth[k] + w.x_smooth[k - 1]) / (T * T);
      a2 += a * a;
      ++cnt;
    }
    theta[0] = st.f_rms / std::sqrt(a2 / cnt);
    warnings.push_back("equation-error warm start gave m <= 0; started from F_rms/a_rms");
  }
  st.tau = o.estimate_delay ? static_cast<double>(w.delay_samples) : o.delay_s / T;
  st.tau_upper = o.max_delay_s / T;
  st.seg = InitialSegments(st.L, w);
}

// 2. Friction smoothing ε: a margin above the stability limit at the warm
// start (with c floored so that a poor warm start cannot make it tiny).
void ChooseFrictionSmoothing(FitState& st) {
  const FitOptions& o = st.o;
  st.auto_eps = o.friction_epsilon_m_s <= 0.0;
  const double c_for_eps = std::max(st.theta[2], 0.05 * st.f_rms);
  st.eps = st.auto_eps ? o.epsilon_margin * EpsilonLimit(c_for_eps, st.theta[0], st.h)
                       : o.friction_epsilon_m_s;
}

// 3. Solve; if c grew so that ε fell below half its margin, widen ε and
// re-solve; for l1, continue to the smaller refinement scale.
void SolveOutputError(FitState& st, FitResult* out) {
  const FitOptions& o = st.o;
  const Layout& L = st.L;
  double* theta = st.theta;
  std::vector<int> all(L.num_segments), ones(L.num_segments, 1);
  std::iota(all.begin(), all.end(), 0);
  const double first_scale = o.objective == Objective::kL1 ? o.l1_scale_counts : 0.0;
  st.setup = SolveSetup{&st.record, &L, o.substeps, st.eps, first_scale, o.estimate_delay,
                        st.tau_upper};
  int iterations = 0;
  bool first_solve = true;
  for (int attempt = 0; attempt < 4; ++attempt) {
    st.setup.epsilon = st.eps;
    st.cs = Solve(st.setup, all, ones, theta, &st.tau, &st.seg.states, false, o.max_num_iterations,
                  o, &st.problem);
    if (first_solve) out->summary.initial_cost = st.cs.initial_cost;
    first_solve = false;
    iterations += static_cast<int>(st.cs.iterations.size());
    if (!st.auto_eps) break;
    const double limit = EpsilonLimit(theta[2], theta[0], st.h);
    if (st.eps >= 0.5 * o.epsilon_margin * limit) break;
    st.eps = o.epsilon_margin * limit;
  }
  // l1 continuation to a smaller scale; the parameter change in this step says
  // how close the SoftLOne optimum is to the exact l1 optimum.
  if (o.objective == Objective::kL1 && o.l1_refine_scale_counts > 0.0 &&
      o.l1_refine_scale_counts < o.l1_scale_counts) {
    const double before[3] = {theta[0], theta[1], theta[2]};
    const double tau_before = st.tau;
    st.setup.l1_scale = o.l1_refine_scale_counts;
    st.cs = Solve(st.setup, all, ones, theta, &st.tau, &st.seg.states, false, o.max_num_iterations,
                  o, &st.problem);
    iterations += static_cast<int>(st.cs.iterations.size());
    double change = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (before[i] != 0.0) change = std::max(change, std::abs(theta[i] - before[i]) / std::abs(before[i]));
    }
    if (o.estimate_delay && tau_before != 0.0) {
      change = std::max(change, std::abs(st.tau - tau_before) / tau_before);
    }
    out->l1_last_step_change = change;
  }
  out->summary.termination_type = ceres::TerminationTypeToString(st.cs.termination_type);
  out->summary.iterations = iterations;
  out->summary.final_cost = st.cs.final_cost;
  out->estimate = ToPhysical(theta, st.tau, st.T);
  out->epsilon_m_s = st.eps;
  out->epsilon_limit_m_s = EpsilonLimit(theta[2], theta[0], st.h);
  out->substeps = o.substeps;
  out->segment_length_samples = L.length;
  out->num_segments = L.num_segments;
  out->first_sample = L.first;
  out->num_samples_fitted = L.num_segments * L.length;
  out->residual_unit_m = L.unit_m;
  out->saturation_fraction = L.saturation_fraction;
}

// 4. Diagnostics on the unsmoothed residuals y - ŷ.
void DiagnoseResiduals(FitState& st, FitResult* out) {
  const IdentificationRecord& record = st.record;
  const FitOptions& o = st.o;
  const Layout& L = st.L;
  const double* theta = st.theta;
  const double tau = st.tau;
  const double eps = st.eps;
  const Segments& seg = st.seg;
  const Prediction p = Predict(record, L, theta, tau, seg.states, o.substeps, eps);
  const ResidualStats rs = Stats(record, L, p);
  out->residual_rms_counts = rs.rms;
  out->residual_mean_abs_counts = rs.mean_abs;
  out->fit_percent = rs.fit_percent;
  if (o.objective == Objective::kL1) out->l1_mean_abs_residual_counts = rs.mean_abs;
  out->predicted_position_m = p.x;
  {
    std::vector<double> res;
    res.reserve(out->num_samples_fitted);
    int stuck = 0;
    for (std::size_t k = 0; k < p.x.size(); ++k) {
      if (std::isnan(p.x[k])) continue;
      res.push_back((record.position_m[k] - p.x[k]) / L.unit_m);
      stuck += std::abs(p.v[k]) < 2.0 * eps ? 1 : 0;
    }
    out->stuck_fraction = static_cast<double>(stuck) / static_cast<double>(res.size());
    out->residual_autocorrelation = SegmentAutocorrelation(res, L.length, o.autocorrelation_lags);
    const double med = Median(res);
    std::vector<double> dev(res.size());
    for (std::size_t k = 0; k < res.size(); ++k) dev[k] = std::abs(res[k] - med);
    const double sigma_robust = 1.4826 * Median(dev);
    const double thresh = std::max(6.0 * sigma_robust, 3.0);
    for (double e : res) out->outlier_count += std::abs(e - med) > thresh ? 1 : 0;
  }
}

// 5. Covariance (Ceres), scaled by the residual variance.
void EstimateCovariance(FitState& st, FitResult* out) {
  const FitOptions& o = st.o;
  const Layout& L = st.L;
  const double T = st.T;
  double* theta = st.theta;
  double& tau = st.tau;
  const ceres::Solver::Summary& cs = st.cs;
  std::vector<std::string>& warnings = out->summary.warnings;
  const int np = o.estimate_delay ? 4 : 3;
  out->std_covariance = PhysicalParameters{kNaN, kNaN, kNaN, o.estimate_delay ? kNaN : 0.0};
  if (o.compute_covariance) {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::SPARSE_QR;
    co.null_space_rank = -1;
    co.min_reciprocal_condition_number = 1e-14;
    co.num_threads = o.num_threads;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> blocks = {{theta, theta}};
    if (o.estimate_delay) {
      blocks.push_back({theta, &tau});
      blocks.push_back({&tau, &tau});
    }
    if (cov.Compute(blocks, st.problem.get())) {
      const int dof = out->num_samples_fitted - np - 2 * L.num_segments;
      const double s2 = 2.0 * cs.final_cost / std::max(dof, 1);
      Eigen::Matrix4d C = Eigen::Matrix4d::Zero();
      double c33[9];
      cov.GetCovarianceBlock(theta, theta, c33);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) C(i, j) = c33[3 * i + j];
      if (o.estimate_delay) {
        double ct[3], tt = 0.0;
        cov.GetCovarianceBlock(theta, &tau, ct);
        cov.GetCovarianceBlock(&tau, &tau, &tt);
        for (int i = 0; i < 3; ++i) C(i, 3) = C(3, i) = ct[i] * T;
        C(3, 3) = tt * T * T;
      }
      C *= s2;
      const Eigen::MatrixXd Cp = C.topLeftCorner(np, np);
      out->std_covariance.m_kg = std::sqrt(Cp(0, 0));
      out->std_covariance.b_Ns_per_m = std::sqrt(Cp(1, 1));
      out->std_covariance.c_N = std::sqrt(Cp(2, 2));
      if (o.estimate_delay) out->std_covariance.td_s = std::sqrt(Cp(3, 3));
      Eigen::MatrixXd R(np, np);
      for (int i = 0; i < np; ++i)
        for (int j = 0; j < np; ++j) {
          const double d = std::sqrt(Cp(i, i) * Cp(j, j));
          R(i, j) = d > 0.0 ? Cp(i, j) / d : (i == j ? 1.0 : 0.0);
        }
      out->correlation_size = np;
      out->correlation.assign(R.data(), R.data() + np * np);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(R);
      const double lo = es.eigenvalues().minCoeff(), hi = es.eigenvalues().maxCoeff();
      out->correlation_condition_number = lo > 0.0 ? hi / lo : std::numeric_limits<double>::infinity();
      if (o.objective == Objective::kL1) {
        out->covariance_note =
            "assumes white residuals; l1: Gauss-Newton covariance of the SoftLOne-transformed "
            "residuals";
      }
    } else {
      warnings.push_back("Ceres covariance failed (rank-deficient Jacobian): the parameters "
                         "are not all identifiable from this record");
    }
  }
}

// 6. Bootstrap over segments.
void BootstrapSegments(FitState& st, FitResult* out) {
  const FitOptions& o = st.o;
  const Layout& L = st.L;
  const double T = st.T;
  const double* theta = st.theta;
  const double tau = st.tau;
  const Segments& seg = st.seg;
  const SolveSetup& setup = st.setup;
  out->std_bootstrap = PhysicalParameters{kNaN, kNaN, kNaN, o.estimate_delay ? kNaN : 0.0};
  if (o.bootstrap_resamples >= 2) {
    std::mt19937_64 rng(o.bootstrap_seed);
    std::vector<std::array<double, 4>> draws;
    for (int b = 0; b < o.bootstrap_resamples; ++b) {
      std::vector<int> idx, mult;
      ResampleSegments(L.num_segments, &rng, &idx, &mult);
      double th[3] = {theta[0], theta[1], theta[2]};
      double tb = tau;
      std::vector<double> st = seg.states;
      const ceres::Solver::Summary bs = Solve(setup, idx, mult, th, &tb, &st, false,
                                              o.bootstrap_max_iterations, o, nullptr);
      if (bs.termination_type == ceres::FAILURE) continue;
      draws.push_back({th[0], th[1], th[2], tb * T});
    }
    out->bootstrap_resamples = static_cast<int>(draws.size());
    if (draws.size() >= 2) {
      const std::array<double, 4> sd = ColumnStd(draws);
      out->std_bootstrap = PhysicalParameters{sd[0], sd[1], sd[2], o.estimate_delay ? sd[3] : 0.0};
    }
  }
}

// 7. Verdict.
void Judge(FitState& st, FitResult* out) {
  const FitOptions& o = st.o;
  const double* theta = st.theta;
  const double tau = st.tau;
  const double eps = st.eps;
  const bool auto_eps = st.auto_eps;
  const double tau_upper = st.tau_upper;
  const ceres::Solver::Summary& cs = st.cs;
  std::vector<std::string>& warnings = out->summary.warnings;
  FitSummary& s = out->summary;
  const bool finite = std::isfinite(theta[0]) && std::isfinite(theta[1]) && std::isfinite(theta[2]);
  if (!finite) {
    s.usable = false;
    s.message = "the solver returned non-finite parameters";
  } else if (cs.termination_type == ceres::FAILURE || cs.termination_type == ceres::USER_FAILURE) {
    s.usable = false;
    s.message = "Ceres failed: " + cs.message;
  } else {
    s.usable = true;
    s.message = "ok";
  }
  if (cs.termination_type == ceres::NO_CONVERGENCE) {
    warnings.push_back("Ceres stopped at max_num_iterations = " + std::to_string(o.max_num_iterations) +
                       " before converging; raise it");
  }
  if (theta[1] <= 1e-12) warnings.push_back("b is at its lower bound 0: not identifiable from this record");
  if (theta[2] <= 1e-12) warnings.push_back("c is at its lower bound 0: not identifiable from this record");
  if (o.estimate_delay && (tau <= 1e-9 || tau >= tau_upper - 1e-9)) {
    warnings.push_back("the delay estimate is at a bound of [0, max_delay_s]");
  }
  if (!auto_eps && eps < out->epsilon_limit_m_s) {
    std::ostringstream os;
    os << "friction_epsilon_m_s = " << eps << " m/s is below the explicit-integration limit c h/(2m) = "
       << out->epsilon_limit_m_s << " m/s: the fit's friction chatters; raise ε or substeps";
    warnings.push_back(os.str());
  }
  if (std::isfinite(out->std_covariance.m_kg)) {
    const double rel[3] = {out->std_covariance.m_kg / theta[0], out->std_covariance.b_Ns_per_m / theta[1],
                           out->std_covariance.c_N / theta[2]};
    const char* nm[3] = {"m", "b", "c"};
    for (int i = 0; i < 3; ++i) {
      if (rel[i] > 0.5) {
        warnings.push_back(std::string(nm[i]) + " is poorly determined: covariance 1σ is " +
                           Percent(rel[i]) + " of its value; excite more (longer, wider band)");
      }
    }
  }
  if (out->correlation_condition_number > 1e4) {
    warnings.push_back("parameters are strongly correlated (correlation condition number " +
                       std::to_string(out->correlation_condition_number) + "); widen the excitation band");
  }
  if (out->fit_percent < 90.0) {
    warnings.push_back("the model explains the record poorly (fit " + std::to_string(out->fit_percent) +
                       " %): check the device, the delay and the units");
  }
  if (out->stuck_fraction > 0.5) {
    warnings.push_back("the device is stuck " + Percent(out->stuck_fraction) +
                       " of the time: friction dominates, m and b are poorly excited; raise the amplitude");
  }
  const double outlier_fraction = static_cast<double>(out->outlier_count) / out->num_samples_fitted;
  if (outlier_fraction > 1e-3) {
    warnings.push_back(std::to_string(out->outlier_count) + " residuals (" + Percent(outlier_fraction) +
                       ") are outliers (encoder glitches?)" +
                       (o.objective == Objective::kL2 ? "; the l1 objective is robust to them" : ""));
  }
}

}  // namespace

namespace {
// Stages 1-7 of the rigid fit on a prepared state.
void RunRigidStages(FitState& st, FitResult* out) {
  StartFromEquationError(st, out);  // 1
  ChooseFrictionSmoothing(st);      // 2
  SolveOutputError(st, out);        // 3
  DiagnoseResiduals(st, out);       // 4
  detail::AnalyseResidualSpectrum(st.record, st.L, out->predicted_position_m, st.o, out);
  EstimateCovariance(st, out);      // 5
  BootstrapSegments(st, out);       // 6
  Judge(st, out);                   // 7
}
}  // namespace

detail::RigidSolution detail::FitRigid(const IdentificationRecord& record, const FitOptions& o) {
  const auto t_start = Clock::now();
  RigidSolution sol;
  sol.result.objective = o.objective;
  sol.layout = CheckAndLayout(record, o, &sol.result.summary.warnings);
  FitState st(record, sol.layout, o);
  RunRigidStages(st, &sol.result);
  sol.result.summary.fit_seconds = Seconds(t_start);
  std::copy(st.theta, st.theta + 3, sol.theta);
  sol.tau = st.tau;
  sol.eps = st.eps;
  sol.states = st.seg.states;
  return sol;
}

FitResult FitRecord(const IdentificationRecord& record, const FitOptions& o) {
  if (!o.structure.rigid()) return detail::FitStructured(record, o);
  const auto t_start = Clock::now();
  FitResult out;
  out.objective = o.objective;
  const Layout L = CheckAndLayout(record, o, &out.summary.warnings);
  FitState st(record, L, o);
  RunRigidStages(st, &out);
  out.summary.fit_seconds = Seconds(t_start);
  return out;
}

PredictionResult EvaluateOnRecord(const IdentificationRecord& record,
                                  const PhysicalParameters& parameters, const FitOptions& options) {
  FitOptions o = options;
  o.estimate_delay = false;
  o.delay_s = parameters.td_s;
  CheckPositive(parameters.m_kg, "mass m", "kg");
  CheckNonNegative(parameters.b_Ns_per_m, "viscous damping b", "Ns/m");
  CheckNonNegative(parameters.c_N, "Coulomb friction c", "N");
  CheckNonNegative(parameters.td_s, "delay td", "s");
  const Layout L = CheckAndLayout(record, o, nullptr);
  const WarmStart w = EquationErrorFit(record, o, L);
  const double h = L.period_s / o.substeps;
  double theta[3] = {parameters.m_kg, parameters.b_Ns_per_m, parameters.c_N};
  double tau = parameters.td_s / L.period_s;
  const double eps = o.friction_epsilon_m_s > 0.0
                         ? o.friction_epsilon_m_s
                         : o.epsilon_margin * std::max(EpsilonLimit(theta[2], theta[0], h), 1e-12);
  Segments seg = InitialSegments(L, w);
  std::vector<int> all(L.num_segments), ones(L.num_segments, 1);
  std::iota(all.begin(), all.end(), 0);
  SolveSetup setup{&record, &L, o.substeps, eps, 0.0, false, 0.0};
  Solve(setup, all, ones, theta, &tau, &seg.states, true, o.max_num_iterations, o, nullptr);
  const Prediction p = Predict(record, L, theta, tau, seg.states, o.substeps, eps);
  const ResidualStats rs = Stats(record, L, p);
  return PredictionResult{rs.rms, rs.fit_percent, rs.count, rs.rms * rs.rms * rs.count};
}

PredictionResult EvaluateOnRecord(const IdentificationRecord& record,
                                  const PhysicalParameters& parameters,
                                  const ElementParameters& elements, const FitOptions& options) {
  if (options.structure.rigid()) return EvaluateOnRecord(record, parameters, options);
  return detail::EvaluateStructured(record, parameters, elements, options);
}

}  // namespace hapticrig::sysid
