#pragma once
/// @file
/// The nonlinear hybrid plant of the paper's Fig. 2(a), sampled.
///
/// Continuous part (device rigidly coupled to an optional human, Eq. 1 and 9):
///
///   (m + m_h) x'' + (b + b_h) x' + k_h (x - x_hand) + f_c = F_a(t - t_d) + F_ext(t)
///
/// with Coulomb friction f_c = c sgn(x') while sliding; at x' = 0 the mass
/// sticks (f_c balances the net applied force) while |net applied force| <= c.
/// The force the human exerts on the device is
///   F_h = F_ext - m_h x'' - b_h x' - k_h (x - x_hand).
///
/// Discrete part: the actuator command is saturated to ±max_force, held (ZOH)
/// from the instant it is set and delayed by t_d (an integer number of samples
/// exactly; a fractional remainder splits the sample). The position is
/// quantized by the encoder of Fig. 3 (see QuantizePosition).
///
/// Integration is exact: between friction events the dynamics are linear with
/// constant input and are propagated with the closed form / matrix exponential,
/// so with c = 0 the sampled states equal the ZOH-equivalent discrete model of
/// Eq. 10 to rounding. Friction events (the instant the velocity reaches zero)
/// are solved in closed form: without a hand spring t* = (M/β) log(1 - β v/f);
/// with one (k_h > 0) the first zero of the damped-oscillator velocity
/// e^{-σt}[v cos(rt) + (a - σv) sin(rt)/r] (cosh/sinh when overdamped) by
/// atan/atanh. Optionally (PlantOptions::event_tolerance_s > 0) coupled events
/// are instead bracketed on event_substeps sub-intervals and refined by the
/// Illinois method to that width: an independent check of the closed form and
/// the speed/accuracy knob measured in cpp/bench/plant_bench.cc.
///
/// A scene computes only what it needs: the code path (spring or not,
/// friction or not, delay integer / fractional / none) is chosen once at
/// construction; no human means F_h is not computed; Δ = 0 means no
/// quantization.
///
/// Opt-in elements (PlantElements, issue 14; all absent = the rigid plant
/// above, bit for bit, on the same code path):
///
///  - Structural mode (mode_f_hz > 0): motor side x1 (mass m1 = (1 - r) m;
///    actuator, encoder, b and c act there) and handle side x2 (mass
///    m2 = r m + m_h; the hand acts there), joined by k_m, b_m:
///      m1 x1'' = F_a - b x1' - k_m (x1 - x2) - b_m (x1' - x2') - f_c
///      m2 x2'' = -k_m (x2 - x1) - b_m (x2' - x1') - b_h x2' - k_h (x2 - x_hand) + F_ext
///    with k_m = ω² μ, b_m = 2 ζ ω μ, μ = r (1 - r) m, ω = 2π mode_f_hz.
///    position_m() / velocity_m_s() are the motor side (what the encoder
///    reads); handle_position_m() / handle_velocity_m_s() the handle side.
///  - Amplifier lag (amp_bw_hz > 0): F_a' = ω_a (u - F_a), ω_a = 2π amp_bw_hz,
///    u the saturated, delayed, held command; F_a = u without it.
///  - Stiction (c_static > c): Karnopp stick condition; at x1' = 0 the motor
///    side stays stuck while |net applied force| <= c_static, breaks away
///    above it and slides against c.
///  - Encoder jitter (enc_jitter_counts = σ > 0): counts = floor(x1/Δ + σ n + κ)
///    with n ~ N(0, 1) drawn once per sample from a generator seeded by
///    PlantParameters::seed (mt19937_64, Box-Muller), so readings flicker
///    near count edges; the true state is untouched.
///
/// With a mode or an amplifier lag the plant runs on the general path: the
/// full linear state z = [x1, x1', x2, x2', F_a] with inputs w = [u, -c s,
/// F_ext + k_h x_hand] is propagated by the exact ZOH map
/// expm([[A, B], [0, 0]] h) between friction events; a stuck motor side
/// (x1 fixed, x1' = 0) has its own exact map for the rest of the state.
/// Events (motor velocity zero while sliding, |net force| reaching c_static
/// while stuck) are bracketed by a sign test on sub-intervals of at most
/// π/(4 |λ|max) (|λ|max the fastest eigenvalue of A, at least
/// PlantOptions::event_substeps per interval) and refined by the Illinois
/// method to rounding (or to event_tolerance_s when > 0); the state at a
/// trial point inside a sub-interval is the Taylor series of the exponential
/// summed to rounding (its terms decay from the first: |λ|max h <= π/4).
/// A pair of events closer than a sub-interval is not resolved (the sign
/// test sees none).
#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "hapticrig/model/device_model.h"

namespace hapticrig {

/// The human of Eq. (1), rigidly coupled to the device, plus an exogenous
/// (volitional) force. All zero (the default) means nobody touches the device.
struct HumanCoupling {
  double m_h_kg = 0.0;             ///< hand mass m_h [kg], >= 0
  double b_h_Ns_per_m = 0.0;       ///< hand damping b_h [N s/m], >= 0
  double k_h_N_per_m = 0.0;        ///< hand stiffness k_h [N/m], >= 0
  double hand_position_m = 0.0;    ///< rest position x_hand of the hand spring [m]
  double force_N = 0.0;            ///< exogenous force F_ext [N], constant
  /// Per-sample exogenous force [N]: entry i is held over [iT, (i+1)T) and
  /// replaces force_N; after the last entry the last value is held.
  std::vector<double> force_schedule_N;

  /// True when any impedance or force is present.
  bool present() const;
  /// Throws std::invalid_argument naming the bad field and value.
  void Validate() const;
};

/// Everything physical about a simulated scene.
struct PlantParameters {
  double m_kg = 0.1;            ///< device mass m [kg], > 0
  double b_Ns_per_m = 0.0;      ///< device viscous damping b [N s/m], >= 0
  double c_N = 0.0;             ///< Coulomb friction c [N], >= 0
  double delta_m = 0.0;         ///< encoder resolution Δ [m], >= 0 (0: ideal sensor)
  double kappa = 0.5;           ///< encoder initialization κ of Fig. 3, in [0, 1]
  double T_s = 0.001;           ///< sample period T [s], > 0
  double td_s = 0.0;            ///< actuator delay t_d [s], >= 0
  double max_force_N = 0.0;     ///< actuator saturation [N]; 0 means unlimited
  HumanCoupling human;          ///< who touches the device
  double x0_m = 0.0;            ///< initial position [m] (both sides with a mode)
  double v0_m_s = 0.0;          ///< initial velocity [m/s] (both sides with a mode)
  PlantElements elements;       ///< opt-in mode, amplifier lag, stiction, jitter (default none)
  std::uint64_t seed = 0;       ///< seed of the encoder-jitter generator

  /// m, b, c, Δ, T, t_d, max_force and the elements from a device model;
  /// κ = 0.5, no human, seed 0.
  static PlantParameters FromModel(const DeviceModel& model);
  /// Throws std::invalid_argument naming the bad value ("kappa must be in
  /// [0, 1], got 1.5").
  void Validate() const;
};

/// Speed/accuracy knobs of the integrator.
struct PlantOptions {
  /// With a hand spring (k_h > 0): 0 (default) locates velocity zeros in
  /// closed form, exactly; > 0 brackets them on event_substeps sub-intervals
  /// and refines them by the Illinois method to this width [s]. Uncoupled
  /// events are always exact.
  double event_tolerance_s = 0.0;
  /// Sub-intervals per integration interval for bracketing (only with
  /// event_tolerance_s > 0). Velocity zeros of the coupled oscillator are
  /// π/ω_d apart, so a pair inside one sub-interval (missed) needs
  /// T/event_substeps > π/ω_d. >= 1.
  int event_substeps = 2;
  /// Integrate a rigid scene on the general path (full linear state, events
  /// bracketed and refined) instead of the closed-form rigid path: the
  /// independent check of the general path against the closed forms, and
  /// its cost in plant_bench. Elements (mode, amplifier lag) always use it.
  bool general_path = false;

  void Validate() const;
};

/// Encoder of Fig. 3: counts = floor(x/Δ + κ), x̂ = Δ·counts. The error
/// x̂ - x lies in [(κ-1)Δ, κΔ): κ = 0 truncates (x̂ <= x), κ = 1 rounds up,
/// κ = 0.5 rounds to nearest; crossing the count boundary at x = (j - κ)Δ
/// switches the error between κΔ and (κ-1)Δ as in the paper's Section V-C2.
/// Counts saturate at the int64 range (NaN gives the minimum).
std::int64_t QuantizePosition(double x_m, double delta_m, double kappa) noexcept;

/// The sampled plant. Not thread-safe; the tick methods are noexcept and do
/// not allocate.
class Plant {
 public:
  explicit Plant(const PlantParameters& params, const PlantOptions& options = PlantOptions{});

  /// Back to t = 0 at (x0, v0) of the parameters, zero command, empty delay line.
  void Reset();
  /// Back to t = 0 at the given state (the parameters' x0, v0 are unchanged).
  /// Throws std::invalid_argument for a non-finite state.
  void ResetTo(double x_m, double v_m_s);

  /// Actuator command [N] held (ZOH) from now until the next call; saturated
  /// to ±max_force. A non-finite value is replaced by 0.
  void SetCommand(double force_N) noexcept;
  /// Exogenous human force [N] from the next interval on (replaces the schedule).
  void SetHumanForce(double force_N) noexcept;
  /// Rest position of the hand spring [m] from the next interval on.
  void SetHandPosition(double x_m) noexcept;

  /// Advances the plant by one sample period T.
  void Advance() noexcept;

  double time_s() const noexcept { return static_cast<double>(sample_) * T_; }
  std::uint64_t sample_index() const noexcept { return sample_; }
  /// Motor-side position x1 [m] (the only position without a mode).
  double position_m() const noexcept { return x_; }
  /// Motor-side velocity x1' [m/s].
  double velocity_m_s() const noexcept { return v_; }
  /// Handle-side position x2 [m] (x1 without a structural mode).
  double handle_position_m() const noexcept { return mode_ ? x2_ : x_; }
  /// Handle-side velocity x2' [m/s] (x1' without a structural mode).
  double handle_velocity_m_s() const noexcept { return mode_ ? v2_ : v_; }
  /// Force the amplifier applies now [N]: the lag state F_a with amp_bw_hz
  /// > 0, else the held command (command_N(); it acts t_d later).
  double actuator_force_N() const noexcept { return amp_ ? fa_ : command_; }
  /// True while the (motor side of the) mass is stuck by friction (velocity exactly 0).
  bool stuck() const noexcept { return friction_ && v_ == 0.0; }
  /// Encoder counts (0 when Δ = 0), with this sample's jitter draw if any.
  std::int64_t encoder_counts() const noexcept;
  /// Quantized position x̂ [m] (x itself when Δ = 0).
  double measured_position_m() const noexcept;
  /// Force the human exerts on the device at time_s() [N] (left limit:
  /// with the forces of the interval that ended there); 0 without a human.
  double human_force_N() const noexcept { return human_force_; }
  /// The held actuator command after saturation [N].
  double command_N() const noexcept { return command_; }
  /// Number of friction events (stick or reversal) so far.
  std::uint64_t friction_events() const noexcept { return events_; }
  /// Energy dissipated by Coulomb friction since Reset [J] (c times the path
  /// length while sliding; exact).
  double friction_work_J() const noexcept { return friction_work_; }
  /// True when the scene runs on the general path (a mode, an amplifier lag
  /// or PlantOptions::general_path).
  bool general_path() const noexcept { return general_; }
  /// Sub-intervals per sample used to bracket events on the general path.
  int general_substeps() const noexcept { return gen_substeps_; }

  const PlantParameters& parameters() const noexcept { return p_; }
  const PlantOptions& options() const noexcept { return opt_; }

  /// Linear propagator over a fixed length h: [x; v] <- P [x; v] + g f for a
  /// constant force f [N] (friction, actuator, human and spring preload summed).
  struct Propagator {
    double p11 = 1, p12 = 0, p21 = 0, p22 = 1, g1 = 0, g2 = 0;
    double h = 0;
  };

 private:
  using AdvanceFn = void (Plant::*)() noexcept;
  template <bool kSpring, bool kFriction, int kDelay>
  void AdvanceImpl() noexcept;
  template <bool kSpring, bool kFriction>
  void Interval(double f, const Propagator& full, const Propagator& sub) noexcept;
  template <bool kSpring>
  void SlideAnyLength(double f, double length) noexcept;
  void ComputeHumanForce(double f_last) noexcept;
  double ExternalForce() const noexcept;
  Propagator MakePropagator(double h) const;
  // Closed form from (x, v) over time t with constant force f (friction included).
  double VelocityAt(double x, double v, double f, double t) const noexcept;
  void StateAt(double* x, double* v, double f, double t) const noexcept;
  // Local time of the first velocity zero in (0, len] for a coupled slide, or -1.
  double LocateZeroCoupled(double x, double v, double f, double len, double s) const noexcept;
  // Closed-form first velocity zero t > 0 of a coupled slide (infinity if none).
  double FirstZeroCoupled(double x, double v, double f) const noexcept;
  template <bool kBracketed>
  void CoupledFriction(double f, const Propagator& full, const Propagator& sub) noexcept;

  // General path (mode, amplifier lag): full linear state, see the file comment.
  static constexpr int kN = 5;  // z = [x1, x1', x2, x2', F_a]
  static constexpr int kW = 3;  // w = [u, friction -c s, handle-side force]
  using Vec = Eigen::Matrix<double, kN, 1, Eigen::DontAlign>;
  using Aug = Eigen::Matrix<double, kN + kW, kN + kW, Eigen::DontAlign>;
  struct LinearMap {  // z <- phi z + gam w over a fixed length h
    Eigen::Matrix<double, kN, kN, Eigen::DontAlign> phi;
    Eigen::Matrix<double, kN, kW, Eigen::DontAlign> gam;
    double h = 0;
  };
  struct SegmentMaps {  // one constant-input stretch of an interval, as sub-intervals
    LinearMap slide, stick;
    int n = 1;
  };
  void AdvanceWithJitter() noexcept;
  void InitGeneral();
  LinearMap MakeLinearMap(const Aug& aug, double h) const;
  void AdvanceGeneral() noexcept;
  void GeneralSegment(double u, double e, const SegmentMaps& maps) noexcept;
  void GeneralStep(double u, double e, const SegmentMaps& maps) noexcept;
  Vec StateVec() const noexcept;
  void SetState(const Vec& z) noexcept;
  // Net force on the motor side, friction excluded [N].
  double NetMotorForce(const Vec& z, double u, double e) const noexcept;
  void ComputeHumanForceGeneral(double u, double e) noexcept;
  void DrawJitter() noexcept;

  PlantParameters p_;
  PlantOptions opt_;
  AdvanceFn advance_ = nullptr;

  // Elements: the flags and c_static with the hot members, the general
  // path's matrices and the jitter generator (cold for a rigid scene) last.
  double cs_ = 0;                  // breakaway force c_static (= c without stiction)
  bool general_ = false, mode_ = false, amp_ = false, jitter_ = false;
  double noise_counts_ = 0;        // this sample's jitter draw [counts]
  double spare_counts_ = 0;        // the second normal of the last Box-Muller pair
  bool has_spare_ = false;

  // Derived constants.
  double T_ = 0, M_ = 0, beta_ = 0, k_ = 0, c_ = 0;
  double inv_M_ = 0, a_ = 0;  // 1/M, β/M
  double sigma_ = 0, omega2_ = 0, delta2_ = 0;  // coupled: σ = β/2M, ω² = k/M, δ = σ² - ω²
  double r_ = 0;                   // sqrt(|δ|)
  bool bracketed_ = false;         // coupled events by Illinois (event_tolerance_s > 0)
  bool one_zero_per_interval_ = true;  // T r < π or overdamped: sign test suffices
  bool friction_ = false, human_ = false;
  int delay_k_ = 0;
  double delay_frac_ = 0;  // fractional part of t_d/T, in [0, 1)
  Propagator full_, sub_, first_, first_sub_, second_, second_sub_;

  // State.
  double x_ = 0, v_ = 0;
  std::uint64_t sample_ = 0;
  double command_ = 0;
  std::vector<double> history_;  // delay line of held commands, size k + 2
  std::size_t head_ = 0;         // index of the newest entry
  double ext_force_ = 0;
  bool ext_override_ = false;
  double hand_position_ = 0;
  double human_force_ = 0;
  double friction_work_ = 0;
  std::uint64_t events_ = 0;

  // Elements.
  int delay_mode_ = 0;             // 0 none, 1 integer, 2 fractional
  int gen_substeps_ = 1;
  double x2_ = 0, v2_ = 0, fa_ = 0;
  AdvanceFn advance_inner_ = nullptr;  // wrapped by AdvanceWithJitter
  // The general path's maps and the jitter generator live on the heap
  // (allocated at construction, copied deeply), so a rigid scene's Plant
  // keeps its size and layout.
  struct Cold {
    Aug aug_slide = Aug::Zero(), aug_stick = Aug::Zero();
    double m1 = 0;  // motor-side mass (M without a mode)
    SegmentMaps seg_full, seg_first, seg_second;
    std::mt19937_64 rng;
  };
  struct ColdBox {
    std::unique_ptr<Cold> p = std::make_unique<Cold>();
    ColdBox() = default;
    ColdBox(const ColdBox& o) : p(std::make_unique<Cold>(*o.p)) {}
    ColdBox& operator=(const ColdBox& o) {
      if (this != &o) p = std::make_unique<Cold>(*o.p);
      return *this;
    }
    ColdBox(ColdBox&&) noexcept = default;
    ColdBox& operator=(ColdBox&&) noexcept = default;
    Cold* operator->() const noexcept { return p.get(); }
  };
  ColdBox g_;
};

}  // namespace hapticrig
