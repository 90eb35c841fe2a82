// The structured fit (issue 14): the rigid fit of fit.cc, then the elements
// of FitOptions::structure (amplifier lag, structural mode, stiction),
// warm-started from the frequency response and refitted with everything else
// in the time domain by the model of structured_model.h. See fit.h.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <complex>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <sstream>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "fit_internal.h"
#include "hapticrig/common/check.h"
#include "hapticrig/sysid/signal_tools.h"
#include "hapticrig/sysid/structured_model.h"

namespace hapticrig::sysid {

std::vector<std::string> ModelStructure::Elements() const {
  std::vector<std::string> e;
  if (amp_lag) e.emplace_back("amp_lag");
  if (mode) e.emplace_back("mode");
  if (stiction) e.emplace_back("stiction");
  return e;
}

std::string ModelStructure::Name() const {
  if (rigid()) return "rigid";
  std::string s;
  for (const auto& e : Elements()) s += (s.empty() ? "" : "+") + e;
  return s;
}

ModelStructure ModelStructure::FromString(const std::string& name) {
  ModelStructure s;
  if (name == "rigid" || name.empty()) return s;
  std::size_t start = 0;
  while (start <= name.size()) {
    const std::size_t end = std::min(name.find('+', start), name.size());
    const std::string e = name.substr(start, end - start);
    if (e == "amp_lag") {
      s.amp_lag = true;
    } else if (e == "mode") {
      s.mode = true;
    } else if (e == "stiction") {
      s.stiction = true;
    } else {
      ThrowInvalid("unknown plant element \"", e, "\" in structure \"", name,
                   "\"; use \"rigid\" or elements amp_lag, mode, stiction joined by '+' "
                   "(e.g. \"mode+amp_lag\")");
    }
    start = end + 1;
  }
  return s;
}

namespace detail {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Element parameter bounds for one record.
struct ElementBounds {
  double lo[kElementBlock];
  double hi[kElementBlock];
};

ElementBounds Bounds(double period_s, double band_low_hz, double c_N) {
  ElementBounds b{};
  b.lo[0] = std::max(2.0, 0.5 * band_low_hz);
  b.hi[0] = 0.49 / period_s;
  b.lo[1] = 1e-3;
  b.hi[1] = 1.5;
  b.lo[2] = 0.01;
  b.hi[2] = 0.95;
  b.lo[3] = 0.5;
  b.hi[3] = 2.0 / period_s;
  b.lo[4] = 0.0;
  b.hi[4] = 20.0 * c_N + 1.0;
  return b;
}

// Indices of the element block that the structure leaves constant.
std::vector<int> ConstantElements(const ModelStructure& s) {
  std::vector<int> c;
  if (!s.mode) {
    for (int j = 0; j < 3; ++j) c.push_back(j);
  }
  if (!s.amp_lag) c.push_back(3);
  if (!s.stiction) c.push_back(4);
  return c;
}

std::vector<int> ConstantStates(const ModelStructure& s) {
  std::vector<int> c;
  if (!s.mode) {
    c.push_back(2);
    c.push_back(3);
  }
  if (!s.amp_lag) c.push_back(4);
  return c;
}

struct StructuredResidual {
  const double* y;
  const double* force;
  int k0;
  int length;
  StructuredSetup setup;
  double inv_unit;
  double l1_scale;  // 0: l2
  double weight;    // sqrt of the bootstrap multiplicity (1: the fit itself)

  template <typename T>
  bool operator()(const T* theta, const T* elements, const T* state, T* residual) const {
    SimulateStructuredSegment(theta, elements, state, force, k0, length, setup, residual);
    for (int i = 0; i < length; ++i) {
      T r = (T(y[k0 + i]) - residual[i]) * inv_unit;
      if (l1_scale > 0.0) {
        using std::sqrt;
        const T q = r / l1_scale;
        r = r * sqrt(T(2.0) / (T(1.0) + sqrt(T(1.0) + q * q)));
      }
      residual[i] = weight * r;
    }
    return true;
  }
};

struct Problem {
  std::unique_ptr<ceres::Problem> problem;
  ceres::Solver::Summary summary;
};

Problem SolveStructured(const IdentificationRecord& record, const Layout& L,
                        const StructuredSetup& setup, double l1_scale, double* theta,
                        double* elements, std::vector<double>* states, bool states_only,
                        const ElementBounds& eb, const FitOptions& o,
                        const std::vector<int>* segments = nullptr,
                        const std::vector<int>* multiplicity = nullptr) {
  Problem p;
  p.problem = std::make_unique<ceres::Problem>();
  ceres::Problem& pr = *p.problem;
  StructuredSetup shared = setup;
  shared.cache = std::make_shared<ZohCache>();
  const std::vector<int> const_el = ConstantElements(setup.structure);
  const std::vector<int> const_st = ConstantStates(setup.structure);
  const int count = segments != nullptr ? static_cast<int>(segments->size()) : L.num_segments;
  for (int s = 0; s < count; ++s) {
    const int i = segments != nullptr ? (*segments)[s] : s;
    const double w = multiplicity != nullptr ? std::sqrt(static_cast<double>((*multiplicity)[s])) : 1.0;
    auto* f = new StructuredResidual{record.position_m.data(), record.force_N.data(),
                                     L.first + i * L.length, L.length, shared, 1.0 / L.unit_m,
                                     l1_scale, w};
    auto* cost = new ceres::AutoDiffCostFunction<StructuredResidual, ceres::DYNAMIC, 3,
                                                 kElementBlock, kStructuredStates>(f, L.length);
    double* st = states->data() + kStructuredStates * i;
    pr.AddResidualBlock(cost, nullptr, theta, elements, st);
    if (!const_st.empty()) pr.SetManifold(st, new ceres::SubsetManifold(kStructuredStates, const_st));
  }
  pr.SetManifold(elements, new ceres::SubsetManifold(kElementBlock, const_el));
  pr.SetParameterLowerBound(theta, 0, 1e-9);
  pr.SetParameterLowerBound(theta, 1, 0.0);
  pr.SetParameterLowerBound(theta, 2, 0.0);
  for (int j = 0; j < kElementBlock && !states_only; ++j) {
    if (std::find(const_el.begin(), const_el.end(), j) != const_el.end()) continue;
    pr.SetParameterLowerBound(elements, j, eb.lo[j]);
    pr.SetParameterUpperBound(elements, j, eb.hi[j]);
  }
  if (states_only) {
    pr.SetParameterBlockConstant(theta);
    pr.SetParameterBlockConstant(elements);
  }
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = o.max_num_iterations;
  so.function_tolerance = o.function_tolerance;
  so.parameter_tolerance = o.parameter_tolerance;
  so.gradient_tolerance = 1e-12;
  so.num_threads = o.num_threads;
  so.logging_type = ceres::SILENT;
  InterruptCallback interrupt(o);
  interrupt.Install(&so);
  ceres::Solve(so, p.problem.get(), &p.summary);
  interrupt.ThrowIfAborted();
  return p;
}

std::vector<double> PredictStructured(const IdentificationRecord& r, const Layout& L,
                                      const StructuredSetup& setup, const double* theta,
                                      const double* elements, const std::vector<double>& states,
                                      std::vector<double>* v) {
  const std::size_t n = r.time_s.size();
  std::vector<double> x(n, kNaN);
  if (v != nullptr) v->assign(n, kNaN);
  for (int i = 0; i < L.num_segments; ++i) {
    const int k0 = L.first + i * L.length;
    SimulateStructuredSegment<double>(theta, elements, states.data() + kStructuredStates * i,
                                      r.force_N.data(), k0, L.length, setup, x.data() + k0,
                                      v != nullptr ? v->data() + k0 : nullptr);
  }
  return x;
}

// The structured states from the rigid ones: no deflection, F_a at the held command.
std::vector<double> ExpandStates(const IdentificationRecord& r, const Layout& L,
                                 const std::vector<double>& rigid_states, double tau) {
  const int n = static_cast<int>(std::floor(tau));
  std::vector<double> s(kStructuredStates * L.num_segments, 0.0);
  for (int i = 0; i < L.num_segments; ++i) {
    const int k0 = L.first + i * L.length;
    s[kStructuredStates * i + 0] = rigid_states[2 * i];
    s[kStructuredStates * i + 1] = rigid_states[2 * i + 1];
    s[kStructuredStates * i + 4] = r.force_N[std::max(0, k0 - n - 1)];
  }
  return s;
}

// Each segment's deflection (d, d') and F_a from the end of the previous
// segment simulated with the current parameters: the rigid start knows
// nothing of them, and a lightly damped mode still rings across a boundary.
void PropagateInternalStates(const IdentificationRecord& r, const Layout& L,
                             const StructuredSetup& setup, const double* theta,
                             const double* elements, std::vector<double>* states) {
  std::vector<double> x(L.length + 1);
  double end[kStructuredStates];
  for (int i = 0; i + 1 < L.num_segments; ++i) {
    const int k0 = L.first + i * L.length;
    SimulateStructuredSegment<double>(theta, elements, states->data() + kStructuredStates * i,
                                      r.force_N.data(), k0, L.length + 1, setup, x.data(), nullptr,
                                      end);
    double* next = states->data() + kStructuredStates * (i + 1);
    for (int j = 2; j < kStructuredStates; ++j) next[j] = end[j];
  }
}

double MotorMass(const double* theta, const double* elements, const ModelStructure& s) {
  return s.mode ? (1.0 - elements[2]) * theta[0] : theta[0];
}

// Frequency-response ratio of the measured to the rigid model's position,
// R(f) = S_Fy / S_Fŷ, with the coherence of F and y as the weight.
struct ResponseRatio {
  std::vector<double> f;
  std::vector<std::complex<double>> ratio;
  std::vector<double> weight;
};

ResponseRatio RatioToRigid(const IdentificationRecord& r, const Layout& L,
                           const std::vector<double>& rigid_prediction, double f_lo, double f_hi,
                           int nfft) {
  const int first = L.first, count = L.num_segments * L.length;
  std::vector<double> y(count), yh(count), F(count);
  for (int i = 0; i < count; ++i) {
    y[i] = r.position_m[first + i];
    yh[i] = rigid_prediction[first + i];
    F[i] = r.force_N[first + i];
  }
  const CrossSpectra sy = WelchSpectra(F, y, nfft, L.period_s);
  const CrossSpectra sh = WelchSpectra(F, yh, nfft, L.period_s);
  ResponseRatio out;
  for (std::size_t i = 1; i < sy.frequency_hz.size(); ++i) {
    const double f = sy.frequency_hz[i];
    if (f < f_lo || f > f_hi || std::abs(sh.sxy[i]) == 0.0) continue;
    out.f.push_back(f);
    out.ratio.push_back(sy.sxy[i] / sh.sxy[i]);
    const double coh = std::norm(sy.sxy[i]) / std::max(sy.sxx[i] * sy.syy[i], 1e-300);
    out.weight.push_back(coh);
  }
  return out;
}

// The mode's ratio of motor-side responses (b neglected): with s = jω,
//   R = (s²/(1 - r) + 2ζω_m s + ω_m²) / (s² + 2ζω_m s + ω_m²),
// the amplifier's 1/(1 + s/ω_a).
std::complex<double> ModeRatio(double f, double fm, double zeta, double r) {
  const std::complex<double> s(0.0, 2.0 * M_PI * f);
  const double w = 2.0 * M_PI * fm;
  return (s * s / (1.0 - r) + 2.0 * zeta * w * s + w * w) / (s * s + 2.0 * zeta * w * s + w * w);
}

std::complex<double> LagRatio(double f, double bw) {
  return 1.0 / std::complex<double>(1.0, f / bw);
}

double RatioError(const ResponseRatio& rr, double fm, double zeta, double r, double bw) {
  double e = 0.0;
  for (std::size_t i = 0; i < rr.f.size(); ++i) {
    std::complex<double> model(1.0, 0.0);
    if (fm > 0.0) model *= ModeRatio(rr.f[i], fm, zeta, r);
    if (bw > 0.0) model *= LagRatio(rr.f[i], bw);
    const std::complex<double> q = std::log(rr.ratio[i] / model);
    e += rr.weight[i] * std::norm(q);
  }
  return e;
}

std::vector<double> LogGrid(double lo, double hi, int n) {
  std::vector<double> g(n);
  for (int i = 0; i < n; ++i) g[i] = lo * std::pow(hi / lo, n == 1 ? 0.0 : double(i) / (n - 1));
  return g;
}

// Warm start of the mode and the lag by a grid over the response ratio.
void WarmStartElements(const ResponseRatio& rr, const ModelStructure& s, const ElementBounds& eb,
                       double band_lo, double band_hi, double period_s, double* el) {
  if (s.mode && el[0] <= 0.0) {
    const double lo = std::max({band_lo, 5.0, eb.lo[0]});
    const double hi = std::min(band_hi * 1.05, 0.45 / period_s);
    double best = std::numeric_limits<double>::infinity();
    const double zetas[] = {0.01, 0.02, 0.04, 0.08, 0.15, 0.3};
    for (double f : LogGrid(lo, std::max(hi, lo * 1.01), 80)) {
      for (double z : zetas) {
        for (double r = 0.05; r < 0.81; r += 0.05) {
          const double e = RatioError(rr, f, z, r, 0.0);
          if (e < best) {
            best = e;
            el[0] = f;
            el[1] = z;
            el[2] = r;
          }
        }
      }
    }
  }
  if (s.mode) {
    if (el[1] <= 0.0) el[1] = 0.05;
    if (el[2] <= 0.0) el[2] = 0.3;
  }
  if (s.amp_lag && el[3] <= 0.0) {
    double best = std::numeric_limits<double>::infinity();
    for (double bw : LogGrid(std::max(band_lo, 1.0), std::min(20.0 * band_hi, eb.hi[3]), 60)) {
      const double e = RatioError(rr, s.mode ? el[0] : 0.0, el[1], el[2], bw);
      if (e < best) {
        best = e;
        el[3] = bw;
      }
    }
  }
}

std::string Num(double x, int precision = 3) {
  std::ostringstream os;
  os.precision(precision);
  os << x;
  return os.str();
}

}  // namespace

FitResult FitStructured(const IdentificationRecord& record, const FitOptions& o) {
  const auto t_start = Clock::now();
  const ModelStructure structure = o.structure;
  // 1. The rigid fit (no covariance) as the start; its segment bootstrap only
  // when the delay is estimated (the structured fit keeps the rigid fit's
  // delay, so the delay's bootstrap σ is the rigid fit's).
  FitOptions ro = o;
  ro.structure = ModelStructure{};
  ro.compute_covariance = false;
  ro.bootstrap_resamples = o.estimate_delay ? o.bootstrap_resamples : 0;
  RigidSolution rigid = FitRigid(record, ro);
  const Layout& L = rigid.layout;
  const double T = L.period_s;
  const double h = T / o.substeps;
  FitResult out;
  out.objective = o.objective;
  out.structure = structure;
  out.warm_start = rigid.result.warm_start;
  // The record's own warnings (saturation); the rigid start's diagnostics are not this fit's.
  CheckAndLayout(record, o, &out.summary.warnings);
  const double band_lo = rigid.result.residual_spectrum.excited_low_hz;
  const double band_hi = rigid.result.residual_spectrum.excited_high_hz;
  double theta[3] = {rigid.theta[0], rigid.theta[1], rigid.theta[2]};
  const ElementBounds eb = Bounds(T, band_lo, std::max(theta[2], 1e-3));
  // 2. Element warm start from the response ratio.
  double el[kElementBlock] = {o.element_start.mode_f_hz, o.element_start.mode_zeta,
                              o.element_start.mode_mass_ratio, o.element_start.amp_bw_hz,
                              o.element_start.c_static_N > 0.0
                                  ? std::max(o.element_start.c_static_N - theta[2], 0.0)
                                  : 0.0};
  if (structure.mode || structure.amp_lag) {
    const int nfft = std::min(o.spectrum_nfft, L.num_segments * L.length);
    int n2 = 64;
    while (n2 * 2 <= nfft) n2 *= 2;
    const ResponseRatio rr =
        RatioToRigid(record, L, rigid.result.predicted_position_m, std::max(band_lo, 1.0),
                     std::min(band_hi, 0.45 / T), n2);
    WarmStartElements(rr, structure, eb, band_lo, band_hi, T, el);
  }
  if (structure.stiction && el[4] <= 0.0) el[4] = 0.3 * theta[2] + 1e-3;
  for (int j = 0; j < kElementBlock; ++j) {
    if (structure.mode || j > 2) el[j] = std::clamp(el[j], eb.lo[j], eb.hi[j]);
  }
  // 3. Solve; widen ε when the motor-side limit c h/(2 m1) moved above it.
  StructuredSetup setup;
  setup.structure = structure;
  setup.substeps = o.substeps;
  setup.period_s = T;
  setup.stribeck_factor = o.stribeck_factor;
  setup.tau_samples = rigid.tau;
  const bool auto_eps = o.friction_epsilon_m_s <= 0.0;
  const auto eps_limit = [&](const double* th, const double* e) {
    return (th[2] + (structure.stiction ? e[4] : 0.0)) * h / (2.0 * MotorMass(th, e, structure));
  };
  setup.epsilon_m_s = auto_eps ? std::max(rigid.eps, o.epsilon_margin * eps_limit(theta, el))
                               : o.friction_epsilon_m_s;
  std::vector<double> states = ExpandStates(record, L, rigid.states, rigid.tau);
  PropagateInternalStates(record, L, setup, theta, el, &states);
  const double first_scale = o.objective == Objective::kL1 ? o.l1_scale_counts : 0.0;
  Problem p;
  int iterations = 0;
  // The structured problem converges more slowly than the rigid one (the
  // segments' deflection states): at least 300 iterations.
  FitOptions so = o;
  so.max_num_iterations = std::max(o.max_num_iterations, 300);
  for (int attempt = 0; attempt < 4; ++attempt) {
    p = SolveStructured(record, L, setup, first_scale, theta, el, &states, false, eb, so);
    if (attempt == 0) out.summary.initial_cost = p.summary.initial_cost;
    iterations += static_cast<int>(p.summary.iterations.size());
    if (!auto_eps) break;
    const double limit = eps_limit(theta, el);
    if (setup.epsilon_m_s >= 0.5 * o.epsilon_margin * limit) break;
    setup.epsilon_m_s = o.epsilon_margin * limit;
  }
  if (o.objective == Objective::kL1 && o.l1_refine_scale_counts > 0.0 &&
      o.l1_refine_scale_counts < o.l1_scale_counts) {
    const double before[3] = {theta[0], theta[1], theta[2]};
    p = SolveStructured(record, L, setup, o.l1_refine_scale_counts, theta, el, &states, false, eb,
                        so);
    iterations += static_cast<int>(p.summary.iterations.size());
    double change = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (before[i] != 0.0) change = std::max(change, std::abs(theta[i] - before[i]) / before[i]);
    }
    out.l1_last_step_change = change;
  }
  out.summary.termination_type = ceres::TerminationTypeToString(p.summary.termination_type);
  out.summary.iterations = iterations + rigid.result.summary.iterations;
  out.summary.final_cost = p.summary.final_cost;
  out.estimate = PhysicalParameters{theta[0], theta[1], theta[2], rigid.tau * T};
  out.elements = ElementParameters{structure.mode ? el[0] : 0.0, structure.mode ? el[1] : 0.0,
                                   structure.mode ? el[2] : 0.0, structure.amp_lag ? el[3] : 0.0,
                                   structure.stiction ? theta[2] + el[4] : 0.0};
  out.epsilon_m_s = setup.epsilon_m_s;
  out.epsilon_limit_m_s = eps_limit(theta, el);
  out.substeps = o.substeps;
  out.segment_length_samples = L.length;
  out.num_segments = L.num_segments;
  out.first_sample = L.first;
  out.num_samples_fitted = L.num_segments * L.length;
  out.residual_unit_m = L.unit_m;
  out.saturation_fraction = L.saturation_fraction;

  // 4. Residual diagnostics.
  std::vector<double> v;
  out.predicted_position_m = PredictStructured(record, L, setup, theta, el, states, &v);
  {
    std::vector<double> res;
    double sum_y = 0.0, se = 0.0, sa = 0.0, sy = 0.0;
    int stuck = 0;
    for (std::size_t k = 0; k < v.size(); ++k) {
      if (std::isnan(out.predicted_position_m[k])) continue;
      const double e = (record.position_m[k] - out.predicted_position_m[k]) / L.unit_m;
      res.push_back(e);
      sum_y += record.position_m[k];
      stuck += std::abs(v[k]) < 2.0 * setup.epsilon_m_s ? 1 : 0;
    }
    const double mean_y = sum_y / res.size();
    for (std::size_t k = 0, j = 0; k < v.size(); ++k) {
      if (std::isnan(out.predicted_position_m[k])) continue;
      se += res[j] * res[j];
      sa += std::abs(res[j]);
      const double dy = (record.position_m[k] - mean_y) / L.unit_m;
      sy += dy * dy;
      ++j;
    }
    out.residual_rms_counts = std::sqrt(se / res.size());
    out.residual_mean_abs_counts = sa / res.size();
    if (o.objective == Objective::kL1) out.l1_mean_abs_residual_counts = out.residual_mean_abs_counts;
    out.fit_percent = sy > 0.0 ? 100.0 * (1.0 - std::sqrt(se / sy)) : 0.0;
    out.stuck_fraction = static_cast<double>(stuck) / res.size();
    out.residual_autocorrelation = SegmentAutocorrelation(res, L.length, o.autocorrelation_lags);
    const double med = Median(res);
    std::vector<double> dev(res.size());
    for (std::size_t k = 0; k < res.size(); ++k) dev[k] = std::abs(res[k] - med);
    const double thresh = std::max(6.0 * 1.4826 * Median(dev), 3.0);
    for (double e : res) out.outlier_count += std::abs(e - med) > thresh ? 1 : 0;
  }
  AnalyseResidualSpectrum(record, L, out.predicted_position_m, o, &out);

  // 5. Covariance of θ and the elements.
  out.std_covariance = PhysicalParameters{kNaN, kNaN, kNaN, 0.0};
  out.elements_std_covariance = ElementParameters{kNaN, kNaN, kNaN, kNaN, kNaN};
  out.std_bootstrap = PhysicalParameters{kNaN, kNaN, kNaN, 0.0};
  if (o.compute_covariance) {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::SPARSE_QR;
    co.null_space_rank = -1;
    co.min_reciprocal_condition_number = 1e-14;
    co.num_threads = o.num_threads;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> blocks = {
        {theta, theta}, {el, el}, {theta, el}};
    if (cov.Compute(blocks, p.problem.get())) {
      const int np = 3 + structure.num_element_parameters();
      const int dof = out.num_samples_fitted - np - 2 * L.num_segments;
      const double s2 = 2.0 * p.summary.final_cost / std::max(dof, 1);
      double ct[9], ce[kElementBlock * kElementBlock], cte[3 * kElementBlock];
      cov.GetCovarianceBlock(theta, theta, ct);
      cov.GetCovarianceBlock(el, el, ce);
      cov.GetCovarianceBlock(theta, el, cte);
      out.std_covariance = PhysicalParameters{std::sqrt(s2 * ct[0]), std::sqrt(s2 * ct[4]),
                                              std::sqrt(s2 * ct[8]), 0.0};
      const auto sd = [&](int j, bool on) {
        return on ? std::sqrt(s2 * ce[j * kElementBlock + j]) : kNaN;
      };
      // c_static = c + excess: var = var c + var e + 2 cov(c, e).
      const double var_cs = s2 * (ct[8] + ce[4 * kElementBlock + 4] + 2.0 * cte[2 * kElementBlock + 4]);
      out.elements_std_covariance =
          ElementParameters{sd(0, structure.mode), sd(1, structure.mode), sd(2, structure.mode),
                            sd(3, structure.amp_lag),
                            structure.stiction ? std::sqrt(std::max(var_cs, 0.0)) : kNaN};
      // Correlation of θ and the free elements.
      std::vector<int> idx;  // 0..2 θ, 3.. elements j + 3
      for (int j = 0; j < 3; ++j) idx.push_back(j);
      const std::vector<int> cst = ConstantElements(structure);
      for (int j = 0; j < kElementBlock; ++j) {
        if (std::find(cst.begin(), cst.end(), j) == cst.end()) idx.push_back(3 + j);
      }
      const auto C = [&](int a, int b) {
        if (a < 3 && b < 3) return ct[3 * a + b];
        if (a >= 3 && b >= 3) return ce[(a - 3) * kElementBlock + (b - 3)];
        if (a < 3) return cte[a * kElementBlock + (b - 3)];
        return cte[b * kElementBlock + (a - 3)];
      };
      const int n = static_cast<int>(idx.size());
      Eigen::MatrixXd R(n, n);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const double d = std::sqrt(C(idx[i], idx[i]) * C(idx[j], idx[j]));
          R(i, j) = d > 0.0 ? C(idx[i], idx[j]) / d : (i == j ? 1.0 : 0.0);
        }
      out.correlation_size = n;
      out.correlation.assign(R.data(), R.data() + n * n);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(R);
      const double lo = es.eigenvalues().minCoeff(), hi = es.eigenvalues().maxCoeff();
      out.correlation_condition_number =
          lo > 0.0 ? hi / lo : std::numeric_limits<double>::infinity();
    } else {
      out.summary.warnings.push_back(
          "Ceres covariance failed (rank-deficient Jacobian): the " + structure.Name() +
          " parameters are not all identifiable from this record");
    }
  }
  out.covariance_note = "assumes white residuals; structured fit (" + structure.Name() + ")";

  // 5b. Segment bootstrap (as the rigid fit's): refits of θ, the elements and
  // the states on segments resampled with replacement (weights sqrt of the
  // multiplicity), from the fit's solution, bootstrap_max_iterations each.
  // The delay stays the rigid fit's: its bootstrap σ is the rigid start's.
  out.bootstrap_resamples = 0;
  out.elements_std_bootstrap = ElementParameters{kNaN, kNaN, kNaN, kNaN, kNaN};
  if (o.bootstrap_resamples >= 2) {
    std::mt19937_64 rng(o.bootstrap_seed);
    std::vector<std::array<double, 8>> draws;  // m, b, c, f, zeta, r, bw, c_static
    FitOptions bo = o;
    bo.max_num_iterations = o.bootstrap_max_iterations;
    const double scale = o.objective == Objective::kL1 && o.l1_refine_scale_counts > 0.0 &&
                                 o.l1_refine_scale_counts < o.l1_scale_counts
                             ? o.l1_refine_scale_counts
                             : first_scale;
    for (int b = 0; b < o.bootstrap_resamples; ++b) {
      std::vector<int> idx, mult;
      ResampleSegments(L.num_segments, &rng, &idx, &mult);
      double th[3] = {theta[0], theta[1], theta[2]};
      double e[kElementBlock];
      std::copy(el, el + kElementBlock, e);
      std::vector<double> sb = states;
      const Problem bp = SolveStructured(record, L, setup, scale, th, e, &sb, false, eb, bo, &idx, &mult);
      if (bp.summary.termination_type == ceres::FAILURE) continue;
      draws.push_back({th[0], th[1], th[2], e[0], e[1], e[2], e[3], th[2] + e[4]});
    }
    out.bootstrap_resamples = static_cast<int>(draws.size());
    if (draws.size() >= 2) {
      const std::array<double, 8> sd = ColumnStd(draws);
      out.std_bootstrap = PhysicalParameters{
          sd[0], sd[1], sd[2], o.estimate_delay ? rigid.result.std_bootstrap.td_s : 0.0};
      out.elements_std_bootstrap =
          ElementParameters{structure.mode ? sd[3] : kNaN, structure.mode ? sd[4] : kNaN,
                            structure.mode ? sd[5] : kNaN, structure.amp_lag ? sd[6] : kNaN,
                            structure.stiction ? sd[7] : kNaN};
    }
    out.covariance_note += "; segment bootstrap " + std::to_string(out.bootstrap_resamples) +
                           " resamples (the delay kept at the rigid fit's, its sigma the rigid "
                           "fit's bootstrap)";
  } else {
    out.covariance_note += ", no bootstrap";
  }

  // 6. Verdict.
  FitSummary& s = out.summary;
  bool finite = std::isfinite(theta[0]) && std::isfinite(theta[1]) && std::isfinite(theta[2]);
  for (double e : el) finite = finite && std::isfinite(e);
  if (!finite) {
    s.usable = false;
    s.message = "the solver returned non-finite parameters";
  } else if (p.summary.termination_type == ceres::FAILURE ||
             p.summary.termination_type == ceres::USER_FAILURE) {
    s.usable = false;
    s.message = "Ceres failed: " + p.summary.message;
  } else {
    s.usable = true;
    s.message = "ok";
  }
  if (p.summary.termination_type == ceres::NO_CONVERGENCE) {
    s.warnings.push_back("Ceres stopped at max_num_iterations = " +
                         std::to_string(so.max_num_iterations) + " before converging; raise it");
  }
  const auto at_bound = [&](int j) {
    return el[j] <= eb.lo[j] * (1.0 + 1e-6) || el[j] >= eb.hi[j] * (1.0 - 1e-6);
  };
  if (structure.mode) {
    if (at_bound(0)) s.warnings.push_back("mode_f_hz is at a bound of [" + Num(eb.lo[0]) + ", " +
                                          Num(eb.hi[0]) + "] Hz: no mode in the data's band");
    if (at_bound(2)) s.warnings.push_back("mode_mass_ratio is at a bound of [0.01, 0.95]");
    if (at_bound(1)) s.warnings.push_back("mode_zeta is at a bound of [0.001, 1.5]");
    if (el[0] > 0.9 * band_hi) {
      s.warnings.push_back("the mode at " + Num(el[0]) + " Hz is at or above the top of the "
                           "excited band (" + Num(band_hi) +
                           " Hz): its parameters rest on little data; excite higher");
    }
  }
  if (structure.amp_lag && at_bound(3)) {
    s.warnings.push_back("amp_bw_hz is at a bound of [" + Num(eb.lo[3]) + ", " + Num(eb.hi[3]) +
                         "] Hz: the lag is not seen in the data");
  }
  if (structure.stiction && el[4] <= 1e-9) {
    s.warnings.push_back("c_static is at its lower bound c: no stiction seen in the data");
  }
  if (out.fit_percent < 90.0) {
    s.warnings.push_back("the model explains the record poorly (fit " + Num(out.fit_percent) +
                         " %): check the device, the delay and the units");
  }
  out.summary.fit_seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  return out;
}

PredictionResult EvaluateStructured(const IdentificationRecord& record,
                                    const PhysicalParameters& parameters,
                                    const ElementParameters& elements, const FitOptions& options) {
  FitOptions o = options;
  o.estimate_delay = false;
  o.delay_s = parameters.td_s;
  // The states-only solve creeps (a lightly damped mode's deflection states
  // converge slowly): the fit's relative cost tolerance would stop it at
  // twice the residual, so it runs to a tight tolerance.
  o.function_tolerance = std::min(o.function_tolerance, 1e-10);
  o.parameter_tolerance = std::min(o.parameter_tolerance, 1e-12);
  o.max_num_iterations = std::max(o.max_num_iterations, 500);
  CheckPositive(parameters.m_kg, "mass m", "kg");
  CheckNonNegative(parameters.b_Ns_per_m, "viscous damping b", "Ns/m");
  CheckNonNegative(parameters.c_N, "Coulomb friction c", "N");
  const ModelStructure& s = o.structure;
  if (s.mode) {
    CheckPositive(elements.mode_f_hz, "mode_f_hz", "Hz");
    if (!(elements.mode_mass_ratio > 0.0 && elements.mode_mass_ratio < 1.0)) {
      ThrowInvalid("mode_mass_ratio must be in (0, 1), got ", elements.mode_mass_ratio);
    }
  }
  if (s.amp_lag) CheckPositive(elements.amp_bw_hz, "amp_bw_hz", "Hz");
  if (s.stiction && !(elements.c_static_N >= parameters.c_N)) {
    ThrowInvalid("c_static = ", elements.c_static_N, " N must be >= c = ", parameters.c_N, " N");
  }
  const Layout L = CheckAndLayout(record, o, nullptr);
  const double T = L.period_s, h = T / o.substeps;
  double theta[3] = {parameters.m_kg, parameters.b_Ns_per_m, parameters.c_N};
  double el[kElementBlock] = {elements.mode_f_hz, elements.mode_zeta, elements.mode_mass_ratio,
                              elements.amp_bw_hz,
                              s.stiction ? elements.c_static_N - parameters.c_N : 0.0};
  const double tau = parameters.td_s / T;
  const double m1 = MotorMass(theta, el, s);
  const double eps = o.friction_epsilon_m_s > 0.0
                         ? o.friction_epsilon_m_s
                         : o.epsilon_margin *
                               std::max((theta[2] + el[4]) * h / (2.0 * m1), 1e-12);
  // Segment states to start from: those of a rigid fit of this record (the
  // states are nuisance parameters; θ and the elements stay fixed below). A
  // rigid states-only solve with the structured θ starts too far away for
  // a lightly damped mode.
  FitOptions ro = o;
  ro.structure = ModelStructure{};
  ro.compute_covariance = false;
  ro.bootstrap_resamples = 0;
  ro.function_tolerance = options.function_tolerance;
  ro.parameter_tolerance = options.parameter_tolerance;
  ro.max_num_iterations = options.max_num_iterations;
  const RigidSolution start = FitRigid(record, ro);
  std::vector<double> states = ExpandStates(record, L, start.states, tau);
  StructuredSetup setup;
  setup.structure = s;
  setup.substeps = o.substeps;
  setup.period_s = T;
  setup.epsilon_m_s = eps;
  setup.stribeck_factor = o.stribeck_factor;
  setup.tau_samples = tau;
  PropagateInternalStates(record, L, setup, theta, el, &states);
  const ElementBounds eb = Bounds(T, 0.0, theta[2]);
  SolveStructured(record, L, setup, 0.0, theta, el, &states, true, eb, o);
  const std::vector<double> x = PredictStructured(record, L, setup, theta, el, states, nullptr);
  double se = 0.0, sum_y = 0.0, sy = 0.0;
  int count = 0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (std::isnan(x[k])) continue;
    sum_y += record.position_m[k];
    ++count;
  }
  const double mean_y = sum_y / count;
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (std::isnan(x[k])) continue;
    const double e = (record.position_m[k] - x[k]) / L.unit_m;
    se += e * e;
    const double dy = (record.position_m[k] - mean_y) / L.unit_m;
    sy += dy * dy;
  }
  const double rms = std::sqrt(se / count);
  return PredictionResult{rms, sy > 0.0 ? 100.0 * (1.0 - std::sqrt(se / sy)) : 0.0, count, se};
}

}  // namespace detail
}  // namespace hapticrig::sysid
