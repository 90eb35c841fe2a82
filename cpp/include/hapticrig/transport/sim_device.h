#pragma once
/// @file
/// The simulated device (sim transport): the sampled plant of plant.h behind
/// the Device lifecycle.
///
/// Timing (device.h): Configure() puts the plant at t = 0 in its initial
/// state; the first Read() returns the sample at t = 0, every later Read()
/// first advances the plant by T. Write(F) sets the actuator command, held
/// (ZOH) until the next Write and applied t_d later; an inactive device holds
/// zero force. With a command resolution r > 0 (options.force_resolution_N,
/// the URI key force_resolution) the plant receives round(F / r) r, as a rig
/// whose protocol carries the force in units of r (rig_link.h) applies it. Read returns counts = floor(x/Δ + κ) and x̂ = Δ counts
/// (x itself when Δ = 0), device_time_us = round(t · 1e6), sequence = reads.
///
/// It presents itself as a rig does (Info()): a name, a serial and a
/// firmware version, not its true model. The serial is "SIM-" and 16 hex
/// digits of the FNV-1a hash of the simulated plant's model (after URI
/// overrides), so the same plant always has the same serial and a changed
/// plant (another m, b, c, Δ, T, t_d or force limit) is another device; who
/// touches it and its initial state do not change it.
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig/transport/device_uri.h"

namespace hapticrig {

struct SimDeviceOptions {
  double kappa = 0.5;     ///< encoder initialization κ (Fig. 3), in [0, 1]
  HumanCoupling human;    ///< who touches the device (default: nobody)
  double x0_m = 0.0;      ///< initial position [m]
  double v0_m_s = 0.0;    ///< initial velocity [m/s]
  PlantOptions plant;     ///< integrator knobs
  std::uint64_t seed = 0; ///< seed of the encoder-jitter generator (model's enc_jitter_counts)
  std::string uri;        ///< reported by Info(); empty: "sim://<model name>"
  /// Force per command unit [N] (Info().force_resolution_N): the plant receives
  /// round(F / it) units of it, as from a rig's link; 0 (default): F as given.
  double force_resolution_N = 0.0;
};

class SimDevice final : public Device {
 public:
  /// Validates the model and options (std::invalid_argument naming the value).
  explicit SimDevice(const DeviceModel& model, const SimDeviceOptions& options = SimDeviceOptions{});

  DeviceInfo Info() const override;
  const DeviceModel& model() const noexcept { return model_; }
  const SimDeviceOptions& options() const noexcept { return options_; }
  /// The plant (ground truth: true position, velocity, human force).
  const Plant& plant() const noexcept { return plant_; }
  Plant& plant() noexcept { return plant_; }

  /// Back to t = 0 at (x_m, v_m_s); the next Read returns the t = 0 sample.
  /// The configured initial state (options().x0_m, v0_m_s) is unchanged.
  /// Not allowed once finalized.
  void ResetState(double x_m, double v_m_s);
  /// Back to t = 0 at the configured initial state.
  void ResetState();
  /// Replaces the human coupling (rebuilds the plant at t = 0).
  void SetHuman(const HumanCoupling& human);

 protected:
  void DoConfigure() override;
  IoStatus DoRead(DeviceSample* out) noexcept override;
  IoStatus DoWrite(double force_N) noexcept override;

 private:
  static PlantParameters MakeParameters(const DeviceModel& model, const SimDeviceOptions& options);

  DeviceModel model_;
  SimDeviceOptions options_;
  Plant plant_;
  bool fresh_ = true;  // next Read returns the current sample without advancing
  std::uint32_t reads_ = 0;
  std::uint32_t writes_ = 0;
  std::string serial_;
};

/// Query keys accepted by sim:// URIs, in the order listed in error messages.
const std::vector<std::string>& SimUriKeys();

/// Opens `sim://NAME`, `sim://FILE.json` or `sim://NAME?key=value&...`.
/// NAME is a shipped model, `calibration_dir/NAME/model.json`; a target
/// ending in `.json` is a file (`sim:///abs/path.json` for an absolute path).
/// Query keys (SI units): m, b, c, delta, T, td, max_force (override the
/// model); kappa; m_h, b_h, k_h, x_hand, F_ext (human); x0, v0 (initial
/// state); force_resolution (command resolution [N], see above); event_substeps, event_tolerance (integrator); mode_f_hz,
/// mode_zeta, mode_mass_ratio, amp_bw_hz, c_static, enc_jitter_counts (plant
/// elements, override the model's), seed (jitter generator). Unknown keys or bad
/// values throw std::invalid_argument naming them and listing the keys.
std::unique_ptr<SimDevice> OpenSimDevice(const DeviceUri& uri, const std::string& calibration_dir);

}  // namespace hapticrig
