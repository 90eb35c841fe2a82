// Bindings for cpp/include/hapticrig/analysis/spring_damper_batch.h: the batch
// kernel behind python/hapticrig/analysis/batch.py (arrays in, arrays out; the
// GIL is released while rows are computed).
#include <pybind11/complex.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <complex>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "hapticrig/analysis/crossing_bounds.h"
#include "hapticrig/analysis/spring_damper_batch.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

using analysis::BoundaryOptions;
using analysis::OffsetPlant;
using analysis::UncoupledBoundary;
using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

Arr Flat(const Arr& a, const char* name, py::ssize_t rows) {
  if (a.ndim() != 1) {
    throw std::invalid_argument(std::string(name) + " must be a 1-D array, got " +
                                std::to_string(a.ndim()) + " dimensions");
  }
  if (rows >= 0 && a.shape(0) != rows) {
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(a.shape(0)) +
                                " rows, expected " + std::to_string(rows) +
                                " (one per configuration)");
  }
  return a;
}

py::tuple UncoupledBoundariesPy(double period, double gain,
                                std::vector<std::complex<double>> zero_offsets,
                                std::vector<std::complex<double>> pole_offsets,
                                int delay_samples, int filter_order, const Arr& B,
                                const Arr& one_minus_a, const std::optional<Arr>& K,
                                int polish_steps, bool verify, double verify_rel,
                                double real_root_rel, double routh_rel, int max_degree,
                                int threads) {
  OffsetPlant plant{period, gain, std::move(zero_offsets), std::move(pole_offsets)};
  BoundaryOptions opt;
  opt.polish_steps = polish_steps;
  opt.verify = verify;
  opt.verify_rel = verify_rel;
  opt.real_root_rel = real_root_rel;
  opt.routh_rel = routh_rel;
  opt.max_degree = max_degree;
  opt.threads = threads;
  const Arr Bf = Flat(B, "B", -1);
  const py::ssize_t M = Bf.shape(0);
  const Arr of = Flat(one_minus_a, "one_minus_a", M);
  std::optional<Arr> Kf;
  if (K) Kf = Flat(*K, "K", M);
  std::vector<UncoupledBoundary> out(static_cast<std::size_t>(M));
  {
    py::gil_scoped_release release;
    analysis::UncoupledBoundaries(plant, delay_samples, filter_order, Bf.data(), of.data(),
                                  Kf ? Kf->data() : nullptr, static_cast<std::size_t>(M), opt,
                                  out.data());
  }
  py::array_t<double> km(M), th(M), fk(M), ft(M);
  py::array_t<bool> st(M), dec(M);
  auto pkm = km.mutable_data(), pth = th.mutable_data(), pfk = fk.mutable_data(),
       pft = ft.mutable_data();
  auto pst = st.mutable_data(), pdec = dec.mutable_data();
  for (py::ssize_t i = 0; i < M; ++i) {
    const auto& r = out[static_cast<std::size_t>(i)];
    pkm[i] = r.k_max_N_per_m;
    pth[i] = r.theta_star_rad;
    pfk[i] = r.first_k_N_per_m;
    pft[i] = r.first_theta_rad;
    pst[i] = r.stable_at_k;
    pdec[i] = r.decided;
  }
  return py::make_tuple(km, th, fk, ft, st, dec);
}

py::array_t<double> PassivitySupsPy(double period, int delay_samples, int filter_order,
                                    const Arr& K, const Arr& B, const Arr& a,
                                    const Arr& one_minus_a, std::vector<double> theta_grid,
                                    int threads) {
  const Arr Kf = Flat(K, "K", -1);
  const py::ssize_t M = Kf.shape(0);
  const Arr Bf = Flat(B, "B", M), af = Flat(a, "a", M), of = Flat(one_minus_a, "one_minus_a", M);
  py::array_t<double> out(M);
  double* po = out.mutable_data();
  {
    py::gil_scoped_release release;
    analysis::PassivitySups(period, delay_samples, filter_order, Kf.data(), Bf.data(), af.data(),
                            of.data(), static_cast<std::size_t>(M), theta_grid, po, threads);
  }
  return out;
}

// The certified search's plant: rigid (b1, g0, trace_E, det_E), or factored when poles
// are given (a plant with elements); a factored plant needs n poles, n - 1 zeros, gain > 0.
analysis::RigidOffsetPlant BoxPlant(double period, double b1, double g0, double trace_E,
                                    double det_E, double gain,
                                    std::vector<std::complex<double>> zeros,
                                    std::vector<std::complex<double>> poles) {
  if (!poles.empty() && (zeros.size() + 1 != poles.size() || !(gain > 0.0))) {
    std::ostringstream msg;
    msg << "a factored plant needs gain > 0 and one zero fewer than poles, got gain " << gain
        << " m/N, " << zeros.size() << " zero offsets and " << poles.size()
        << " pole offsets; pass the DiscretePlant's gain, zero_offsets, pole_offsets";
    throw py::value_error(msg.str());
  }
  analysis::RigidOffsetPlant plant;
  plant.period_s = period;
  plant.b1 = b1;
  plant.g0 = g0;
  plant.trace_E = trace_E;
  plant.det_E = det_E;
  plant.gain = gain;
  plant.zero_offsets = std::move(zeros);
  plant.pole_offsets = std::move(poles);
  return plant;
}

py::array_t<double> CrossingFreeLevelsPy(double period, double b1, double g0, double trace_E,
                                         double det_E, int delay_samples, int filter_order,
                                         const Arr& B_lo, const Arr& B_hi, const Arr& a_lo,
                                         const Arr& a_hi, double U, std::vector<double> edges,
                                         double gain, std::vector<std::complex<double>> zeros,
                                         std::vector<std::complex<double>> poles) {
  const Arr bl = Flat(B_lo, "B_lo", -1);
  const py::ssize_t M = bl.shape(0);
  const Arr bh = Flat(B_hi, "B_hi", M), al = Flat(a_lo, "a_lo", M), ah = Flat(a_hi, "a_hi", M);
  const analysis::RigidOffsetPlant plant = BoxPlant(period, b1, g0, trace_E, det_E, gain,
                                                    std::move(zeros), std::move(poles));
  py::array_t<double> out(M);
  double* po = out.mutable_data();
  {
    py::gil_scoped_release release;
    analysis::CrossingFreeLevels(plant, delay_samples, filter_order, bl.data(), bh.data(),
                                 al.data(), ah.data(), static_cast<std::size_t>(M), U, edges, po);
  }
  return out;
}

py::array_t<double> StabilityUpperBoundsPy(double period, double b1, double g0, double trace_E,
                                           double det_E, int delay_samples, int filter_order,
                                           const Arr& B_lo, const Arr& B_hi, const Arr& a_lo,
                                           const Arr& a_hi, const Arr& theta_c,
                                           std::vector<double> edges, double gain,
                                           std::vector<std::complex<double>> zeros,
                                           std::vector<std::complex<double>> poles) {
  const Arr bl = Flat(B_lo, "B_lo", -1);
  const py::ssize_t M = bl.shape(0);
  const Arr bh = Flat(B_hi, "B_hi", M), al = Flat(a_lo, "a_lo", M), ah = Flat(a_hi, "a_hi", M);
  const Arr tc = Flat(theta_c, "theta_c", M);
  const analysis::RigidOffsetPlant plant = BoxPlant(period, b1, g0, trace_E, det_E, gain,
                                                    std::move(zeros), std::move(poles));
  py::array_t<double> out(M);
  double* po = out.mutable_data();
  {
    py::gil_scoped_release release;
    analysis::StabilityUpperBounds(plant, delay_samples, filter_order, bl.data(), bh.data(),
                                   al.data(), ah.data(), tc.data(), static_cast<std::size_t>(M),
                                   edges, po);
  }
  return out;
}

py::tuple PassiveKHighsPy(double period, int delay_samples, int filter_order, double b,
                          std::vector<double> theta_grid, std::vector<double> pk_grid,
                          const Arr& B, const Arr& a) {
  const Arr Bf = Flat(B, "B", -1);
  const py::ssize_t M = Bf.shape(0);
  const Arr af = Flat(a, "a", M);
  py::array_t<double> val(M), arg(M);
  double *pv = val.mutable_data(), *pa = arg.mutable_data();
  {
    py::gil_scoped_release release;
    analysis::PassiveKHighs(period, delay_samples, filter_order, b, theta_grid, pk_grid,
                            Bf.data(), af.data(), static_cast<std::size_t>(M), pv, pa);
  }
  return py::make_tuple(val, arg);
}

void InitAnalysis(py::module_& m) {
  m.def("passive_k_highs", &PassiveKHighsPy, R"doc(
Per point (B [Ns/m], a = exp(-2 pi f0 T)): min over theta of (b - B pi_B)/pi_K
[N/m], the top of the passive K range on theta_grid (pi_K > 0 there, given in
pk_grid), refined by parabolic steps; returns (value, theta) (see crossing_bounds.h).)doc",
        py::arg("period"), py::arg("delay_samples"), py::arg("filter_order"), py::arg("b"),
        py::arg("theta_grid"), py::arg("pk_grid"), py::arg("B"), py::arg("a"));
  m.def("stability_upper_bounds", &StabilityUpperBoundsPy, R"doc(
Per box [B_lo, B_hi] x [a_lo, a_hi]: an upper bound [N/m] of the uncoupled K_max
over the box (inf if none is shown), from the z = -1 crossing, certified
crossings on the fixed arcs `edges` and brackets around theta_c (the centre's
crossing, nan if none), for the rigid plant, or the factored one gain prod(W - zero_offsets)/
prod(W - pole_offsets) when pole_offsets are given (see crossing_bounds.h).)doc",
        py::arg("period"), py::arg("b1"), py::arg("g0"), py::arg("trace_E"), py::arg("det_E"),
        py::arg("delay_samples"), py::arg("filter_order"), py::arg("B_lo"), py::arg("B_hi"),
        py::arg("a_lo"), py::arg("a_hi"), py::arg("theta_c"), py::arg("edges"),
        py::arg("gain") = 0.0, py::arg("zero_offsets") = std::vector<std::complex<double>>{},
        py::arg("pole_offsets") = std::vector<std::complex<double>>{});
  m.def("crossing_free_levels", &CrossingFreeLevelsPy, R"doc(
Per box [B_lo, B_hi] x [a_lo, a_hi]: a level L [N/m] such that no crossing K of
the uncoupled loop lies in (L, U] anywhere in the box (inf if not shown), for
the rigid plant (b1 W + g0)/(W^2 - trace_E W + det_E), or the factored one
gain prod(W - zero_offsets)/prod(W - pole_offsets) when pole_offsets are given
(see crossing_bounds.h). edges: ascending arc edges in (0, pi].)doc",
        py::arg("period"), py::arg("b1"), py::arg("g0"), py::arg("trace_E"), py::arg("det_E"),
        py::arg("delay_samples"), py::arg("filter_order"), py::arg("B_lo"), py::arg("B_hi"),
        py::arg("a_lo"), py::arg("a_hi"), py::arg("U"), py::arg("edges"),
        py::arg("gain") = 0.0, py::arg("zero_offsets") = std::vector<std::complex<double>>{},
        py::arg("pole_offsets") = std::vector<std::complex<double>>{});
  m.def("uncoupled_boundaries", &UncoupledBoundariesPy, R"doc(
Uncoupled stability boundary (21) of many spring-damper configurations of one
plant G = gain prod(W - zero_offsets)/prod(W - pole_offsets), W = z - 1, with
delay k samples and filter order n (see spring_damper_batch.h).

B [Ns/m] and one_minus_a (1 - exp(-2 pi f0 T)) per row; K [N/m] per row or None.
Returns (k_max [N/m], theta_star [rad, normalized w* T], first_k [N/m],
first_theta [rad], stable_at_K, decided): rows with decided False must be
answered by the per-configuration path. threads: rows are split over this
many threads (0 = one per core, 1 = the calling thread only).)doc",
        py::arg("period"), py::arg("gain"), py::arg("zero_offsets"), py::arg("pole_offsets"),
        py::arg("delay_samples"), py::arg("filter_order"), py::arg("B"), py::arg("one_minus_a"),
        py::arg("K") = py::none(), py::kw_only(), py::arg("polish_steps") = 3,
        py::arg("verify") = true, py::arg("verify_rel") = 1e-6, py::arg("real_root_rel") = 1e-6,
        py::arg("routh_rel") = 1e-9, py::arg("max_degree") = 24, py::arg("threads") = 0);
  m.def("passivity_sups", &PassivitySupsPy, R"doc(
sup over theta of the passivity function Pi(theta) [Ns/m] (13) per row: the
largest value on theta_grid (ascending, [0, pi]) refined at the three largest
local maxima by parabolic interpolation. K [N/m], B [Ns/m], a = exp(-2 pi f0 T)
and one_minus_a per row (a ignored for n = 0); threads: 0 = one per core.)doc",
        py::arg("period"), py::arg("delay_samples"), py::arg("filter_order"), py::arg("K"),
        py::arg("B"), py::arg("a"), py::arg("one_minus_a"), py::arg("theta_grid"), py::kw_only(),
        py::arg("threads") = 0);
  m.def("polynomial_roots", &analysis::PolynomialRoots,
        "Roots of a real polynomial (ascending coefficients) from its balanced companion matrix.",
        py::arg("coefficients"));
}

const Registrar kReg(50, "analysis", &InitAnalysis);

}  // namespace
}  // namespace hapticrig::bindings
