#pragma once
/// @file
/// Certified crossing levels over boxes of (B, a) for the branch-and-bound of
/// python/hapticrig/analysis/certified.py (its `_crossing_free_above`, here
/// compiled; the Python function stays the reference and the tests compare them).
///
/// Loop of the rigid ZOH plant G(z) = (b1 W + g0)/(W^2 - tr W + det), W = z - 1,
/// with the spring-damper law Q = z^-k (K + B D H^n): z = e^{j theta} is a
/// closed-loop pole at K = F(theta) = -(A(theta) + B C(theta, a)) when Im F = 0,
/// with A = e^{jk theta}/G, C = D H^n, D = (1 - z^-1)/T, H = (1 - a) z/(z - a).
///
/// Over an arc |theta - tc| <= dth and a box B in [B_lo, B_hi], a in [a_lo, a_hi],
/// F lies in the disk of centre F(tc; B_c, a_c) and radius
///   r = (|dA/dtheta| + B_c |dC/dtheta|) dth + (B_hi - B_lo)/2 |C| + B_c |dC/da| (a_hi - a_lo)/2
/// with the sup bounds of the derivatives on the arc in closed form (distances from
/// the plant zero, the filter pole and z = 1 to the arc). An arc whose disk misses
/// the real axis, or lies right of U, holds no crossing K in (L, U]; the others
/// hold crossings of K at most Re F + r, so L is the largest of those (arcs that
/// set L at or above 0.9 U are cut in eight, up to four times). Below theta_min,
/// |F| <= |A| + B |C| bounds the crossing K; the crossing at z = -1 is monotone in
/// B and a. Every bound is inflated by 1e-9 relative against rounding.
#include <complex>
#include <cstddef>
#include <vector>

namespace hapticrig::analysis {

/// The ZOH plant in offset form (the fields of analysis.plant.DiscretePlant): the
/// rigid (b1 W + g0)/(W^2 - trace_E W + det_E) or, when pole_offsets is not empty
/// (a plant with elements), gain prod(W - zero_offsets)/prod(W - pole_offsets), whose
/// arc bounds come from the distances of the arc to each zero and pole:
/// |1/G| <= prod(|W_c - p| + dth)/(gain prod(|W_c - z| - dth)) and
/// |d(1/G)/dW| <= |N'|/|D| + |1/G| sum 1/(|W_c - z| - dth), N = prod(W - p).
struct RigidOffsetPlant {
  double period_s = 1e-3;  ///< T [s]
  double b1 = 0.0;         ///< numerator b1 W + g0 [m/N]
  double g0 = 0.0;
  double trace_E = 0.0;    ///< denominator W^2 - trace_E W + det_E
  double det_E = 0.0;
  double gain = 0.0;                                 ///< factored form: leading coefficient [m/N]
  std::vector<std::complex<double>> zero_offsets;  ///< factored form: zeros minus one
  std::vector<std::complex<double>> pole_offsets;  ///< factored form: poles minus one
  bool factored() const { return !pole_offsets.empty(); }
};

/// For each box i: a level L [N/m] such that no crossing K lies in (L, U] for
/// any (B, a) in the box, or +inf when the arcs cannot show one below U.
/// edges: ascending arc edges in (0, pi] (theta_min = edges[0]).
void CrossingFreeLevels(const RigidOffsetPlant& plant, int delay_samples, int filter_order,
                        const double* B_lo, const double* B_hi, const double* a_lo,
                        const double* a_hi, std::size_t boxes, double U_N_per_m,
                        const std::vector<double>& edges, double* level_N_per_m);

/// For each box i: an upper bound [N/m] of the uncoupled K_max over the box
/// (fact 3 of certified.py, its `_stab_upper`): the z = -1 crossing when it is
/// positive on the whole box; the smallest certified positive crossing on the
/// fixed arcs `edges` (Im F of one strict sign at both ends of an arc for every
/// point of the box, so a crossing lies inside, with K in the arc's disk); and
/// brackets around the centre's own crossing theta_c[i] (nan: none), each cut
/// into eight sub-arcs whose disks hold the crossing K. +inf when nothing is shown.
void StabilityUpperBounds(const RigidOffsetPlant& plant, int delay_samples, int filter_order,
                          const double* B_lo, const double* B_hi, const double* a_lo,
                          const double* a_hi, const double* theta_c, std::size_t boxes,
                          const std::vector<double>& edges, double* upper_N_per_m);

/// For each point i: min over theta of (b - B pi_B(theta, a))/pi_K(theta) [N/m], the
/// upper end of the passive K range on the frequency grid (certified.py's
/// `_passive_hi_many`), with pi_K = (T/2) sin((k + 1/2) theta)/sin(theta/2) and
/// pi_B = -Re{e^{-j(k+1) theta} ((1 - a)/(1 - a e^{-j theta}))^n}; the grid
/// minimum is refined by ten safeguarded parabolic steps. theta_grid holds only
/// frequencies with pi_K > 0 (pi_K given in pk_grid). Returns value and argmin.
void PassiveKHighs(double period_s, int delay_samples, int filter_order, double b_Ns_per_m,
                   const std::vector<double>& theta_grid, const std::vector<double>& pk_grid,
                   const double* B_Ns_per_m, const double* a, std::size_t rows,
                   double* value_N_per_m, double* theta_rad);

}  // namespace hapticrig::analysis
