#pragma once
/// @file
/// Time-domain identification of m, b, c (and optionally t_d) from one
/// excitation record, by multiple-shooting output error (Ceres).
///
/// Model (paper Fig. 2(a), device alone):
///   m x'' + b x' + c sgn(x') = F(t - t_d),   y_k = Q(x(t_k)),
/// fitted with c sgn(v) smoothed to c tanh(v/ε) (see output_error_model.h).
///
/// Inputs:  an IdentificationRecord: per sample k, time t_k [s], quantized
///          position y_k [m] and the commanded force F_k [N] written after
///          reading y_k (held until t_{k+1}); the encoder step Δ [m].
/// Outputs: FitResult: θ̂ = (m, b, c[, t_d]), uncertainties, diagnostics and
///          a Summary (Ceres solver.h style: message, usable flag, one line).
///
/// Method.
///  1. Checks the record (finite, uniform sampling, moves, not saturated,
///     long enough); bad data throws std::invalid_argument saying what to do.
///  2. Warm start: equation error m a + b v + c sgn(v) = F on median-filtered
///     (glitch-robust), Gaussian-smoothed position and equally smoothed force,
///     by linear least squares over samples with |v| above a threshold (the
///     sgn(v) term is wrong near reversals, and those samples are dropped).
///  3. The record is cut into segments of L samples; each segment has its own
///     initial position and velocity as parameters, so a model error cannot
///     accumulate over the record (multiple shooting without continuity
///     constraints: the true state is driven by unmodelled force noise, so it
///     is not continuous with the model's).
///  4. Residuals r_k = (y_k - x̂_k)/Δ in encoder counts. l2: Σ r². l1: the
///     SoftLOne loss Σ 2 s² (sqrt(1 + r_k²/s²) - 1) (≈ 2 s |r_k| for |r_k| >> s)
///     with s = l1_scale_counts, applied per sample (Ceres' LossFunction acts
///     on a whole residual block, here a segment, so each residual is instead
///     transformed to r̃_k with r̃_k² = the loss and solved as least squares),
///     then continued to s = l1_refine_scale_counts; FitResult reports how far
///     the parameters moved in that last step (a measure of the remaining
///     distance to the exact l1 optimum: ~0.1 % at Δ = 52.5 µm, ~2 % at 1.5 mm
///     in tests/bench/bench_identify.py).
///  5. Bounds m > 0, b >= 0, c >= 0, 0 <= t_d <= max_delay_s.
///  6. Covariance: Ceres Covariance of θ, scaled by the residual variance
///     (assumes white residuals). Bootstrap: refits on segments resampled with
///     replacement.
///  7. Residual spectrum (Welch, Hann windows of spectrum_nfft samples over
///     the fitted samples, counts²/Hz) with its peaks flagged: a bin that is
///     the largest within ±3 bins and stands spectrum_peak_factor above the
///     median of the spectrum within ±1 octave. A peak inside the excited band (where the
///     force's spectrum is within 1e-3 of its maximum) warns that the
///     structure leaves a resonance unexplained; one above it that the
///     excitation does not reach it.
///
/// Structures (issue 14). With options.structure beyond rigid the fit first
/// runs the rigid fit above, then warm-starts the elements from the ratio of
/// the measured to the rigid model's frequency response (a grid over the
/// elements' parameters, structured_fit.cc) and refits all of θ, the
/// elements and the segment states (now (x1, v1, d, d', F_a)) with the
/// structured model of structured_model.h; the delay is then known
/// (estimate_delay takes the rigid fit's estimate). The segment bootstrap
/// refits θ, the elements and the states of the structured model on the
/// resampled segments (the delay kept at the rigid fit's; when it is
/// estimated, its bootstrap σ is that of the rigid start's own segment
/// bootstrap): std_bootstrap and elements_std_bootstrap.
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "hapticrig/sysid/structure.h"

namespace hapticrig::sysid {

/// One excitation trial, as recorded in lockstep by the device interface.
struct IdentificationRecord {
  std::vector<double> time_s;      ///< sample times t_k [s], uniform with period_s
  std::vector<double> position_m;  ///< quantized position y_k [m]
  std::vector<double> force_N;     ///< commanded force F_k [N], held over [t_k, t_{k+1})
  double delta_m = 0.0;            ///< encoder step Δ [m]; 0: unquantized
  double period_s = 0.0;           ///< sample period T [s]; 0: taken from time_s
  double max_force_N = 0.0;        ///< actuator limit [N]; 0: unknown / unlimited
  std::string description;         ///< device and excitation, for provenance
};

enum class Objective : std::uint8_t { kL2 = 0, kL1 = 1 };
const char* ToString(Objective objective) noexcept;
/// "l2" or "l1"; anything else throws std::invalid_argument.
Objective ObjectiveFromString(const std::string& name);

struct FitOptions {
  Objective objective = Objective::kL2;
  /// Shooting-segment length [s]; each segment adds 2 parameters. 0 (auto):
  /// long enough to travel segment_travel_counts encoder steps at the
  /// record's RMS speed, clamped to [0.1, 1] s (0.1 s without quantization).
  /// Coarse encoders need long segments: over a short one the motion spans
  /// few counts and the quantization error is correlated with the motion.
  double segment_length_s = 0.0;
  double segment_travel_counts = 50.0;
  /// Integration substeps per sample (S >= 1, Heun's method); ε's stability
  /// limit scales with h = T/S.
  int substeps = 2;
  /// Friction smoothing ε [m/s]; 0 picks epsilon_margin · c h / (2 m).
  double friction_epsilon_m_s = 0.0;
  /// Margin of the automatic ε over the explicit-integration limit (> 1).
  double epsilon_margin = 2.0;
  /// l1: SoftLOne scale [counts] of the first solve, then the refinement scale
  /// (0 skips the refinement).
  double l1_scale_counts = 0.1;
  double l1_refine_scale_counts = 0.01;
  /// Residual unit [m] when the record has Δ = 0 (unquantized sensor).
  double unquantized_scale_m = 1e-6;
  /// Warm start drops samples with |v| below this [m/s]; 0: 15 % of the RMS speed.
  double warm_start_min_speed_m_s = 0.0;
  /// Known delay t_d [s] (used when not estimated) and the estimate's bounds.
  double delay_s = 0.0;
  bool estimate_delay = false;
  double max_delay_s = 0.01;
  int max_num_iterations = 100;
  double function_tolerance = 1e-6;   ///< Ceres: relative cost change to stop
  double parameter_tolerance = 1e-8;  ///< Ceres: relative step to stop
  bool compute_covariance = true;
  /// Bootstrap refits over resampled segments (0: none) and their seed.
  int bootstrap_resamples = 0;
  std::uint64_t bootstrap_seed = 1;
  int bootstrap_max_iterations = 15;
  int num_threads = 1;
  /// Residual autocorrelation lags reported (1 .. N).
  int autocorrelation_lags = 20;
  /// Fraction of samples at the force limit above which the record is refused
  /// (and the lower fraction that warns).
  double saturation_error_fraction = 0.5;
  double saturation_warn_fraction = 0.05;
  /// Elements fitted beyond the rigid mass (default: none).
  ModelStructure structure;
  /// Starting values of the element parameters; a 0 entry is warm-started
  /// from the frequency-response ratio (mode, lag) or c_static = 1.3 c.
  ElementParameters element_start;
  /// Stiction's Stribeck velocity v_s in units of ε (structured_model.h).
  /// 6: the smoothed curve's peak stays within ~10 % of c_s, so the fitted
  /// c_s is the breakaway force of the simulated Karnopp stick (measured on
  /// sim:// Phantom and example devices with c_static/c = 1.3 .. 2.5, breakaway
  /// cycles in the excitation: c_s within 5 %; v_s = 3 ε read 16-25 % high).
  double stribeck_factor = 6.0;
  /// Residual spectrum: Welch window length [samples] (a power of 2, >= 64)
  /// and the factor over the local median that flags a peak.
  int spectrum_nfft = 1024;
  double spectrum_peak_factor = 10.0;
  /// Polled after every Ceres iteration (empty: never). When it returns true
  /// the solve is abandoned and the fit throws FitInterrupted; a caller
  /// maps an operator's Ctrl-C onto it (the Python binding checks the
  /// interpreter's pending signals). A fit takes seconds, longer on a slow
  /// or instrumented build, so it must not block an interrupt to the end.
  std::function<bool()> interrupt_requested;

  /// Throws std::invalid_argument naming the bad field.
  void Validate() const;
};

/// Thrown by FitRecord, EvaluateOnRecord and SelectStructure when
/// FitOptions::interrupt_requested returned true; nothing is returned.
class FitInterrupted : public std::runtime_error {
 public:
  FitInterrupted() : std::runtime_error("system identification interrupted") {}
};

/// Ceres solver.h style: a message, a usable flag, one line for logs.
struct FitSummary {
  bool usable = false;
  std::string message;                ///< why unusable, or "ok"
  std::vector<std::string> warnings;  ///< problems that do not make the fit unusable
  std::string termination_type;       ///< Ceres termination ("CONVERGENCE", ...)
  int iterations = 0;                 ///< Ceres iterations, all stages
  double initial_cost = 0.0;          ///< Ceres cost at the warm start
  double final_cost = 0.0;            ///< Ceres cost at the solution
  double fit_seconds = 0.0;           ///< wall time of the whole fit (incl. bootstrap)
  std::string BriefReport() const;
};

/// m, b, c (and t_d) in SI units.
struct PhysicalParameters {
  double m_kg = 0.0;
  double b_Ns_per_m = 0.0;
  double c_N = 0.0;
  double td_s = 0.0;
};

/// A flagged peak of the residual spectrum.
struct SpectralPeak {
  double frequency_hz = 0.0;
  double ratio = 0.0;            ///< PSD over the local median
  bool in_excited_band = false;  ///< inside [excited_low_hz, excited_high_hz]
};

/// Welch spectrum of the fit's residual y - ŷ [counts²/Hz] and its peaks.
struct ResidualSpectrum {
  std::vector<double> frequency_hz;
  std::vector<double> psd_counts2_per_hz;
  std::vector<SpectralPeak> peaks;
  double excited_low_hz = 0.0;   ///< band where the force's PSD is within 1e-3 of its maximum
  double excited_high_hz = 0.0;
};

struct FitResult {
  Objective objective = Objective::kL2;
  ModelStructure structure;            ///< elements fitted
  ElementParameters elements;          ///< their estimates (0 where absent)
  ElementParameters elements_std_covariance;  ///< 1σ (scaled covariance), NaN when not computed
  ElementParameters elements_std_bootstrap;   ///< 1σ over the segment bootstrap of a structured fit, NaN when not run (rigid: 0, no elements)
  PhysicalParameters estimate;    ///< the fit
  PhysicalParameters warm_start;  ///< the equation-error estimate it started from
  /// 1σ from the scaled Ceres covariance (assumes white residuals); NaN when
  /// not computed. td_s is 0 when the delay was not estimated.
  PhysicalParameters std_covariance;
  std::string covariance_note = "assumes white residuals";
  /// Correlation of (m, b, c[, t_d]) from the covariance (row major) and the
  /// 2-norm condition number of that correlation matrix.
  std::vector<double> correlation;
  int correlation_size = 0;
  double correlation_condition_number = 0.0;
  /// 1σ over bootstrap refits on resampled segments; NaN when not computed.
  PhysicalParameters std_bootstrap;
  int bootstrap_resamples = 0;

  double epsilon_m_s = 0.0;           ///< friction smoothing used
  double epsilon_limit_m_s = 0.0;     ///< c h / (2 m) at the estimate
  int substeps = 0;
  int segment_length_samples = 0;
  int num_segments = 0;
  int first_sample = 0;               ///< first fitted sample (delay history before it)
  int num_samples_fitted = 0;

  double residual_rms_counts = 0.0;   ///< RMS of y - ŷ in counts (unit: see residual_unit_m)
  double residual_mean_abs_counts = 0.0;
  double residual_unit_m = 0.0;       ///< Δ, or unquantized_scale_m
  double fit_percent = 0.0;           ///< 100 (1 - ||y - ŷ|| / ||y - mean(y)||)
  std::vector<double> residual_autocorrelation;  ///< lags 1..N, within segments
  double stuck_fraction = 0.0;        ///< fraction of fitted samples with model |v| < 2ε
  int outlier_count = 0;              ///< |r| > max(6 robust σ, 3 counts)
  double saturation_fraction = 0.0;   ///< fraction of samples at the force limit
  /// l1 only: relative parameter change max_i |Δθ_i/θ_i| in the last
  /// continuation step, and Σ|r| / N [counts] at the solution.
  double l1_last_step_change = 0.0;
  double l1_mean_abs_residual_counts = 0.0;

  std::vector<double> predicted_position_m;  ///< ŷ over the record (NaN where not fitted)
  ResidualSpectrum residual_spectrum;
  FitSummary summary;
};

/// Fits one record. Throws std::invalid_argument for records that cannot give
/// a model (NaN, never moves, saturated, too short, non-uniform sampling).
/// Seven stages, each its own function in fit.cc: 1 equation-error warm
/// start, 2 friction smoothing ε, 3 output-error solve (ε widened, l1
/// continuation), 4 residual diagnostics, 5 covariance, 6 segment bootstrap,
/// 7 verdict and warnings.
FitResult FitRecord(const IdentificationRecord& record, const FitOptions& options = {});

/// How well given parameters explain a record they were not fitted to: the
/// segment initial states are fitted with θ held fixed (same segments,
/// substeps and ε rules as FitRecord).
struct PredictionResult {
  double residual_rms_counts = 0.0;
  double fit_percent = 0.0;
  int num_samples = 0;
  double residual_sum_squares_counts2 = 0.0;  ///< Σ r² [counts²]
};
PredictionResult EvaluateOnRecord(const IdentificationRecord& record,
                                  const PhysicalParameters& parameters,
                                  const FitOptions& options = {});
/// The same for a structured model: `options.structure` says which of
/// `elements` are used.
PredictionResult EvaluateOnRecord(const IdentificationRecord& record,
                                  const PhysicalParameters& parameters,
                                  const ElementParameters& elements, const FitOptions& options);

/// Checks a record as FitRecord does; returns warnings, throws on errors.
std::vector<std::string> CheckRecord(const IdentificationRecord& record, const FitOptions& options);

}  // namespace hapticrig::sysid
