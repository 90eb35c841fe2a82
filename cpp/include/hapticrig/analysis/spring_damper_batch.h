#pragma once
/// @file
/// Batch kernel of the spring-damper classification (Sections III, IV of the
/// paper): the uncoupled stability boundary (21) and the sampled-data
/// passivity supremum (13) of many configurations of one device, one row at a
/// time in a tight loop. It is the compiled twin of
/// python/hapticrig/analysis/batch.py and follows the same steps, so that its
/// answers equal the per-configuration reference path (stability.py,
/// passivity.py) to rounding; a row it cannot decide is flagged, never guessed.
///
/// Plant, in the offset variable W = z - 1 (inputs: actuator force [N],
/// output: position [m]):
///
///   G(z) = gain * prod_i (W - zero_offsets[i]) / prod_j (W - pole_offsets[j])
///
/// strictly proper (more poles than zeros), sampled with period T.
///
/// Spring-damper law with delay k samples and an n-th order velocity filter
/// H(z) = (1 - a) z / (z - a), a = e^{-2 pi f0 T} (n = 0: no filter):
///
///   Q(z) = z^-k (K + B D(z) H(z)^n),   D(z) = (1 - z^-1)/T.
///
/// The characteristic polynomial of 1 + G Q, cleared of denominators and
/// mapped by z = (1 + sT/2)/(1 - sT/2) factor by factor (so it stays well
/// scaled for fast sampling), is affine in K: P~(s) + K R~(s). Then
///  - the K at which a pole crosses |z| = 1 at z = e^{j theta} are theta = 0,
///    theta = pi and the positive roots lambda = W^2 of
///    S = Im(P~(jW) conj R~(jW)) (theta = 2 atan(sqrt(lambda) s0 T/2)), each
///    refined by secant steps on F(theta) = -(z^k / G + B D H^n);
///  - K_max is the upper end of the stable K-interval starting at 0+, found
///    by one Routh-Hurwitz check per crossing-free interval (a Routh pivot too
///    small to trust is decided by companion-matrix eigenvalues instead).
///
/// Passivity (13): Pi(theta) = (T/2) K sin((k + 1/2) theta)/sin(theta/2)
///   - B Re{e^{-j(k+1) theta} H(e^{j theta})^n}; its supremum is the largest
/// value on a given theta grid, refined at the three largest local maxima by
/// safeguarded successive parabolic interpolation.
#include <complex>
#include <cstddef>
#include <vector>

namespace hapticrig::analysis {

/// The discrete plant G(z) in offsets from z = 1 (see the file comment).
struct OffsetPlant {
  double period_s = 1e-3;                          ///< T [s]
  double gain = 0.0;                               ///< leading numerator coefficient [m/N]
  std::vector<std::complex<double>> zero_offsets;  ///< zeros minus one
  std::vector<std::complex<double>> pole_offsets;  ///< poles minus one
  /// Throws std::invalid_argument naming the bad value and the fix.
  void Validate() const;
};

/// Settings of the uncoupled boundary; defaults are those of
/// hapticrig.analysis.stability.DEFAULT_TOLERANCES.
struct BoundaryOptions {
  int polish_steps = 3;          ///< secant steps refining each crossing (0: none)
  bool verify = true;            ///< root-check K_max at K_max (1 -/+ verify_rel)
  double verify_rel = 1e-6;      ///< relative offset of the root checks
  double real_root_rel = 1e-6;   ///< |Im lambda| <= this * |lambda| counts as real
  double routh_rel = 1e-9;       ///< a Routh pivot below this fraction of its row is not trusted
  int max_degree = 24;           ///< rows of higher characteristic degree are not decided
  int threads = 0;               ///< worker threads over rows (0: one per core; 1: none)
  void Validate() const;
};

/// The boundary of one configuration.
struct UncoupledBoundary {
  double k_max_N_per_m = 0.0;  ///< top of the stable K-interval from 0+ (0 if none, inf if unbounded)
  double theta_star_rad = 0.0; ///< normalized crossing frequency w* T of K_max (nan if none)
  double first_k_N_per_m = 0.0;   ///< smallest positive crossing K (inf if none)
  double first_theta_rad = 0.0;   ///< its normalized frequency (nan if none)
  bool stable_at_k = false;  ///< all poles inside |z| = 1 at the given K (false if no K given)
  bool decided = false;      ///< false: the row must go to the per-configuration path
};

/// Uncoupled boundaries of `rows` configurations sharing the plant, the
/// delay k = delay_samples and the filter order n.
///
/// B_Ns_per_m[i]: virtual damping; one_minus_a[i] = 1 - e^{-2 pi f0 T}
/// (ignored for n = 0); K_N_per_m: stiffness at which stability is also
/// decided (nullptr: not decided). Throws std::invalid_argument on bad
/// settings (negative k or n, invalid plant).
void UncoupledBoundaries(const OffsetPlant& plant, int delay_samples, int filter_order,
                         const double* B_Ns_per_m, const double* one_minus_a,
                         const double* K_N_per_m, std::size_t rows,
                         const BoundaryOptions& options, UncoupledBoundary* out);

/// sup over theta of Pi(theta) [Ns/m] for each row (see the file comment).
/// a[i] = e^{-2 pi f0 T}, one_minus_a[i] = 1 - a[i] (both ignored for n = 0);
/// theta_grid: ascending normalized frequencies in [0, pi] (at least 3);
/// threads as BoundaryOptions::threads.
void PassivitySups(double period_s, int delay_samples, int filter_order,
                   const double* K_N_per_m, const double* B_Ns_per_m, const double* a,
                   const double* one_minus_a, std::size_t rows,
                   const std::vector<double>& theta_grid, double* sup_Ns_per_m,
                   int threads = 0);

/// Roots of the real polynomial with ascending coefficients c (c.back() != 0),
/// as eigenvalues of its balanced companion matrix (what numpy.roots computes).
std::vector<std::complex<double>> PolynomialRoots(const std::vector<double>& c);

}  // namespace hapticrig::analysis
