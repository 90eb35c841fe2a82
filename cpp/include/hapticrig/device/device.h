#pragma once
/// @file
/// The device layer: a lifecycle around a transport (after ros2_control's
/// hardware_interface::SystemInterface).
///
///   unconfigured --Configure()--> inactive --Activate()--> active
///        active --Deactivate()--> inactive;  any --Shutdown()--> finalized
///
/// Inactive devices may be read; only active devices accept force. The tick
/// path (Read, Write) is noexcept, does not allocate and reports an IoStatus;
/// lifecycle transitions may throw std::runtime_error / std::invalid_argument.
///
/// Timing contract (the same for every transport): each successful Read()
/// returns the newest sample of the device; Write(F) commands the actuator
/// force F [N] that is then held (ZOH) until the next Write. A simulated
/// device advances its plant by one sample period per Read after the first,
/// so a lockstep loop of Read -> law -> Write is exactly the sampled loop of
/// the paper's Fig. 2(a).
#include <cstdint>
#include <limits>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace hapticrig {

/// Result of one tick-path operation. A timeout is not an error.
enum class IoStatus : std::uint8_t {
  kOk = 0,         ///< fresh sample read / command sent
  kTimeout,        ///< no new report yet (hid_read_timeout returned 0)
  kRefused,        ///< the lifecycle state forbids the operation
  kDisconnected,   ///< the device is gone
  kProtocolError,  ///< a malformed or inconsistent report was rejected
  kFault,          ///< the device reports a fault (e-stop, watchdog, bad field)
  kInvalidCommand, ///< the command itself is bad (e.g. non-finite force)
};
const char* ToString(IoStatus status) noexcept;

enum class LifecycleState : std::uint8_t { kUnconfigured, kInactive, kActive, kFinalized };
const char* ToString(LifecycleState state) noexcept;

/// One sample of the device, as the host sees it.
struct DeviceSample {
  std::int64_t encoder_counts = 0;  ///< raw encoder count
  double position_m = 0.0;          ///< x̂ [m], quantized position (counts / counts_per_m)
  std::int64_t device_time_us = 0;  ///< device clock [µs]
  std::uint32_t sequence = 0;       ///< device report sequence number
  std::uint32_t echoed_sequence = 0;///< newest host command sequence the device has seen
  double measured_force_N = std::numeric_limits<double>::quiet_NaN();  ///< NaN: not measured
  std::uint32_t status_flags = 0;   ///< device status bits (rig/protocol.md)
};

/// What a device says about itself.
struct DeviceInfo {
  std::string uri;               ///< e.g. "sim://phantom", "hid://1209:4852/SN"
  std::string kind;              ///< "sim", "hid" or "usb"
  std::string name;              ///< human-readable description
  std::string serial;            ///< serial number (may be empty)
  std::string firmware_version;  ///< firmware version (may be empty)
  double delta_m = 0.0;          ///< encoder resolution Δ [m/count], exactly the one
                                 ///< position_m = counts · Δ uses (0: unquantized sim)
  double counts_per_m = 0.0;     ///< 1/Δ [counts/m] (0: unquantized sim)
  double max_force_N = 0.0;      ///< actuator limit [N] (0: unlimited)
  double force_resolution_N = 0.0;  ///< force per command unit [N]: the device applies
                                    ///< round(F / it) units (0: the force as given)
  double period_s = 0.0;         ///< nominal report period [s]
};

/// The one JSON form of a DeviceInfo (log headers, run results, rig listings):
/// every field above under its own name and unit.
nlohmann::json ToJson(const DeviceInfo& info);

/// Base class for every device. Subclasses implement the Do* hooks; this
/// class enforces the lifecycle.
class Device {
 public:
  virtual ~Device() = default;
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  LifecycleState state() const noexcept { return state_; }

  void Configure();   ///< unconfigured -> inactive
  void Activate();    ///< inactive -> active
  void Deactivate();  ///< active -> inactive; commands zero force first
  void Shutdown();    ///< any -> finalized; commands zero force first if possible

  /// Newest sample; allowed when inactive or active.
  IoStatus Read(DeviceSample* out) noexcept;
  /// Commands actuator force [N]; refused (kRefused) unless active,
  /// kInvalidCommand for a non-finite force (the device is sent zero).
  IoStatus Write(double force_N) noexcept;
  /// Best effort zero force regardless of state (used on every error path).
  void SafeStop() noexcept;

  virtual DeviceInfo Info() const = 0;
  /// What the transport knows beyond the last IoStatus (e.g. why reports were
  /// rejected, the last error), one line for the end-of-run summary; "" when
  /// there is nothing to add. May allocate: never called inside the tick.
  virtual std::string Diagnostics() const { return {}; }

 protected:
  Device() = default;
  virtual void DoConfigure() = 0;
  virtual void DoActivate() {}
  virtual void DoDeactivate() {}
  virtual void DoShutdown() {}
  virtual IoStatus DoRead(DeviceSample* out) noexcept = 0;
  virtual IoStatus DoWrite(double force_N) noexcept = 0;

 private:
  LifecycleState state_ = LifecycleState::kUnconfigured;
};

}  // namespace hapticrig
