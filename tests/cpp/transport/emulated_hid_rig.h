#pragma once
/// @file
/// An emulated rig behind an emulated Linux hidraw node, for tests that run
/// the real hidapi library, the kernel file interface and the rig protocol end
/// to end without hardware.
///
/// Built on umockdev: the process must run under `umockdev-wrapper` (which
/// preloads libumockdev-preload). The testbed gets a USB HID device
/// 1209:4852 with a sysfs tree as the kernel makes it (usb_device ->
/// usb_interface -> hid -> hidraw/hidraw0) and /dev/hidraw0 backed by a pty
/// whose master end is the "device side". An ioctl handler answers what the
/// hid core answers: HIDIOCGRDESCSIZE, HIDIOCGRDESC (the protocol's report
/// descriptor), HIDIOCGRAWINFO and HIDIOCGFEATURE (the DESCRIPTION report).
///
/// The device side runs the reference firmware's portable logic
/// (rig/firmware, hr_fw_*) on a plant:
///  - Clock::kLockstep: the device advances one period per COMMAND received:
///      on COMMAND k: hr_fw_on_command; u = hr_fw_update_output;
///      counts = plant.step(u * newtons_per_unit); send STATE k+1.
///    STATE 0 (the plant's initial counts) is sent at Start(). This is the
///    sampled loop a lockstep simulator runs, so the host sees exactly the
///    trajectory of the same plant driven directly.
///  - Clock::kFreeRunning: a device thread ticks every period on its own
///    clock, like the firmware's 1 kHz timer, processing whatever commands
///    arrived (so the device watchdog and report loss are real). Device time
///    is the tick count times the period (the timer's count), so STATE
///    timestamps match the plant's time even when the thread runs late.
///
/// Unplug() removes the device from the testbed (sysfs, /dev node, "remove"
/// uevent) and hangs up the node as the kernel does on disconnect, so the
/// host's poll() sees POLLHUP and hid_read_timeout returns -1. A free-running
/// device keeps ticking afterwards (a self-powered board whose cable was
/// pulled), and a lockstep one can be advanced with AdvanceUnattended(): its
/// watchdog then zeroes the force.
///
/// Device-side faults: Options::report_filter sees every STATE report the
/// firmware produces, just before it goes into /dev/hidraw0, and may change
/// its bytes (Reseal() recomputes the CRC after a change that should pass it),
/// drop it, hold it back or send it twice (ReportFate). What the host receives
/// is then exactly what a faulty device would send over the kernel interface;
/// the firmware and the plant underneath keep running unchanged. With the
/// lockstep clock a dropped or held report stalls the exchange (the device
/// only advances on the next COMMAND), which is what a stalled device is.
/// Options::description_filter does the same for the DESCRIPTION feature report.
///
/// The node's queue: the kernel's hidraw keeps up to 64 reports per reader
/// and drops new ones while it is full. The pty behind the emulated node is a
/// byte stream whose buffer (4095 bytes) would split a report when it fills,
/// so the rig stops at 32 queued reports (leaving room for bytes still in the
/// tty layer's flip buffer, which the queue count does not see) and drops new
/// STATE reports whole, as hidraw does; they are counted in
/// Stats::states_not_delivered.
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <memory>

#include "emulated_rig_firmware.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig_firmware.h"

typedef struct _UMockdevTestbed UMockdevTestbed;
typedef struct _UMockdevIoctlBase UMockdevIoctlBase;

namespace hapticrig::testing {

/// The device the emulated rigs present (EmulatedHidRig::DefaultDescription and
/// the vendor-class rig: 40,000 counts/m, so Δ = 25 µm, ±8 N, 1 kHz) with a
/// light handle behind it: m = 0.1 kg, b = 0.5 Ns/m, c = 0.02 N, td = 1 ms.
inline DeviceModel EmulatedRigModel() {
  DeviceModel m;
  m.m_kg = 0.1;
  m.b_Ns_per_m = 0.5;
  m.c_N = 0.02;
  m.delta_m = 25e-6;
  m.T_s = 0.001;
  m.td_s = 0.001;
  m.max_force_N = 8.0;
  m.name = "emulated";
  m.Validate();
  return m;
}

/// The spring-damper the emulated-rig tests render (Eq. 15): K = 200 N/m,
/// B = 1 Ns/m through one 100 Hz low-pass, T = 1 ms.
inline SpringDamperParameters EmulatedRigTestLaw() {
  SpringDamperParameters p;
  p.K_N_per_m = 200.0;
  p.B_Ns_per_m = 1.0;
  p.f0_Hz = 100.0;
  p.n = 1;
  p.T_s = 0.001;
  return p;
}

/// The physics behind the emulated encoder: `step(F)` holds force F [N] for one
/// report period and returns the new encoder count.
struct EmulatedPlant {
  std::int32_t initial_counts = 0;
  std::function<std::int32_t(double force_N)> step;
};

/// The same sampled plant as SimDevice, answering behind the emulated encoder,
/// started at rest at x0 [m].
class PlantBehindEncoder {
 public:
  PlantBehindEncoder(const DeviceModel& model, double x0_m) : plant(Params(model, x0_m)) {}

  Plant plant;

  /// The emulated rig's view of `plant` (valid while this object lives).
  EmulatedPlant Emulated() {
    EmulatedPlant e;
    e.initial_counts = static_cast<std::int32_t>(plant.encoder_counts());
    e.step = [this](double force_N) {
      plant.SetCommand(force_N);
      plant.Advance();
      return static_cast<std::int32_t>(plant.encoder_counts());
    };
    return e;
  }

 private:
  static PlantParameters Params(const DeviceModel& model, double x0_m) {
    PlantParameters p = PlantParameters::FromModel(model);
    p.x0_m = x0_m;
    return p;
  }
};

class EmulatedHidRig {
 public:
  enum class Clock { kLockstep, kFreeRunning };
  /// What becomes of one STATE report on its way to the host.
  enum class ReportFate {
    kSend,      ///< written to the node (with whatever changes the filter made)
    kDrop,      ///< never written: the device stalls or the bus loses it
    kHold,      ///< kept back, then written (in order) just before the next sent report
    kSendTwice, ///< written twice, byte for byte (a replayed report)
  };
  /// Called on the device thread, under the rig's lock, for STATE report
  /// number k (0 = the one sent at Start; k is also its sequence number as the
  /// firmware made it) with its 64 bytes, which it may change in place. It
  /// must not call back into the rig.
  using ReportFilter = std::function<ReportFate(std::uint32_t k, std::uint8_t* report)>;
  struct Options {
    Clock clock = Clock::kLockstep;
    hr_description_report description = DefaultDescription();
    std::string manufacturer = "hapticrig";
    std::string product = "hapticrig haptic rig (emulated)";
    ReportFilter report_filter;  ///< empty: every report is sent as made
    /// Changes the DESCRIPTION feature report (64 bytes) in place before the
    /// host gets it (a device describing itself wrongly); empty: as made.
    std::function<void(std::uint8_t* report)> description_filter;
    /// Who answers behind the node: empty = the portable firmware logic on
    /// the plant; else this device (e.g. the compiled firmware on simavr,
    /// which owns its plant), see emulated_rig_firmware.h.
    std::shared_ptr<EmulatedRigFirmware> firmware;
    /// Lockstep with a firmware device side: a COMMAND computed from an
    /// older STATE than the newest one sent (its echoed_device_sequence) is
    /// delivered to the device but not answered (Stats::commands_unanswered).
    /// A device-clocked host reads before it writes, so such a command is one
    /// it sent outside its loop (the zero force a loop sends when it ends,
    /// before reading the answer to its last command); answering it would
    /// leave a spare report in flight into the next loop, which then drains
    /// two at once whenever the simulated MCU runs ahead of it and loses a
    /// sample. So one report is in flight, as on the sampled loop.
    bool answer_only_when_read = false;
  };
  /// Makes Options::firmware for rigs constructed without one (a test main
  /// that runs these tests against another device side installs it); empty:
  /// the portable logic. May change the options (e.g. the USB strings).
  using FirmwareFactory =
      std::function<std::shared_ptr<EmulatedRigFirmware>(Options& options, const EmulatedPlant& plant)>;
  static void SetFirmwareFactory(FirmwareFactory factory);
  static hr_description_report DefaultDescription();
  /// Recomputes the CRC of a 64-byte report (bytes 62..63 over 0..61).
  static void Reseal(std::uint8_t* report);

  /// What the device side saw and did.
  struct Stats {
    std::uint32_t states_sent = 0;       ///< STATE reports produced by the firmware
    std::uint32_t states_not_delivered = 0;  ///< produced but the node was full/gone
    hr_counters commands{};              ///< the firmware's COMMAND receiver
    std::int16_t output_units = 0;       ///< force the firmware drives now
    bool watchdog_tripped = false;
    std::uint32_t ticks = 0;             ///< plant steps taken
    std::uint32_t feature_reads = 0;     ///< HIDIOCGFEATURE answered
    std::uint32_t states_dropped = 0;    ///< withheld for good by the report filter
    std::uint32_t states_held = 0;       ///< held back by the report filter (sent later)
    std::uint32_t states_doubled = 0;    ///< sent twice by the report filter
    std::int16_t requested_units = 0;    ///< force of the newest valid COMMAND [units]
    bool command_enabled = false;        ///< ENABLE flag of the newest valid COMMAND
    std::uint32_t last_host_sequence = 0;///< host sequence of the newest valid COMMAND
    std::uint32_t commands_unanswered = 0;  ///< see Options::answer_only_when_read
  };

  /// Requires umockdev_in_mock_environment(); throws std::runtime_error otherwise.
  EmulatedHidRig(Options options, EmulatedPlant plant);
  ~EmulatedHidRig();
  EmulatedHidRig(const EmulatedHidRig&) = delete;
  EmulatedHidRig& operator=(const EmulatedHidRig&) = delete;

  const std::string& devnode() const { return devnode_; }
  /// Starts the device side (sends STATE 0 in lockstep mode).
  void Start();
  /// Cable pulled: see the file comment.
  void Unplug();
  /// Writes raw bytes to the host as if the device had sent them (for
  /// malformed-report tests). Lockstep mode only; call while the host waits.
  void InjectRaw(const std::vector<std::uint8_t>& bytes);
  /// Lockstep mode: the device keeps running on its own for duration_us after
  /// the last command (e.g. a self-powered board after Unplug): one firmware
  /// output update at that device time, so the watchdog acts as on the MCU.
  void AdvanceUnattended(std::uint64_t duration_us);
  /// Sets the e-stop input.
  void SetEmergencyStop(bool active);
  Stats stats() const;

 private:
  void RunLockstep();
  void RunFreeRunning();
  void HandleCommandBytes(std::uint64_t now_us);
  void StepAndSend(std::uint64_t now_us);
  void WriteToHost(const std::uint8_t* data, std::size_t n, bool is_state);
  void SendState(std::uint8_t* report);

  Options options_;
  EmulatedPlant plant_;
  UMockdevTestbed* testbed_ = nullptr;
  UMockdevIoctlBase* handler_ = nullptr;
  std::string devnode_ = "/dev/hidraw0";
  std::string syspath_;
  std::string usb_syspath_;
  int master_fd_ = -1;
  int queue_fd_ = -1;  // the pty's host end, opened only to ask how much is queued
  mutable std::mutex mu_;
  hr_fw fw_{};
  Stats stats_{};
  bool estop_ = false;
  bool unplugged_ = false;
  std::uint8_t frame_[HR_REPORT_SIZE] = {};
  std::size_t frame_have_ = 0;
  std::uint64_t lockstep_k_ = 0;
  bool state_sent_ = false;             // a STATE went to the host (answer_only_when_read)
  std::uint32_t last_state_sequence_ = 0;  // the newest one's sequence
  std::vector<std::array<std::uint8_t, HR_REPORT_SIZE>> held_;  // kHold reports, in order
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::atomic<std::uint32_t> feature_reads_{0};

 public:
  /// The ioctl handler's entry (runs on umockdev's worker thread).
  int HandleIoctl(void* client);
};

}  // namespace hapticrig::testing
