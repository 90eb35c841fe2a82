#pragma once
/// @file
/// The compiled ATmega32u4 rig firmware (rig/firmware/avr32u4) running on
/// simavr's cycle-level ATmega32u4 at 16 MHz, with this class playing what is
/// outside the chip:
///
///  - the USB host, through simavr's USB controller ioctls
///    (AVR_IOCTL_USB_RESET / SETUP / READ / WRITE): bus reset, enumeration
///    (device, configuration and string descriptors, SET_ADDRESS,
///    SET_CONFIGURATION, SET_IDLE, the HID report descriptor), the
///    DESCRIPTION feature report (GET_REPORT on endpoint 0), COMMAND reports
///    written to the interrupt OUT endpoint and STATE reports read from the
///    interrupt IN endpoint, polled every `in_poll_interval_cycles`;
///  - the plant at the pins: every substep (1 ms / substeps_per_period) the
///    force at the H-bridge pins, F = ±(OCR1A / ICR1) · F_full with the sign
///    from DIR (PB4) and F_full = max_force_units · newtons_per_unit from the
///    firmware's DESCRIPTION, is held on a `Plant` (the sim:// model, sampled
///    at the substep), and the encoder's A/B levels on PD1/PD0 (INT1/INT0) are
///    stepped in x4 quadrature, spread evenly over the next substep, until the
///    firmware's count can equal the plant's encoder count. At boot the
///    encoder is walked from 0 to the plant's initial count, so the board
///    reports absolute counts.
///  - the e-stop input PD4 (high = stop).
///
/// Time is the simulated MCU's: nothing here waits on a wall clock, so a
/// lockstep session is exact however fast simavr runs. Measurements
/// (Metrics) are in MCU cycles: the tick ISR (PF0 is high while it runs), CPU
/// busy cycles (not sleeping), command -> PWM and watchdog reaction.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig_protocol.h"

struct avr_t;
struct avr_irq_t;

namespace hapticrig::testing {

class AvrRig {
 public:
  struct Options {
    std::string elf_path;            ///< the built hapticrig_avr32u4.elf
    double x0_m = 0.0;               ///< plant start position [m]
    int substeps_per_period = 8;     ///< plant substeps per 1 ms report period
    std::uint32_t in_poll_interval_cycles = 1000;  ///< host polls IN every 62.5 µs
    std::uint32_t min_edge_interval_cycles = 160;  ///< fastest encoder edge train (100 kHz)
  };
  using Report = std::array<std::uint8_t, HR_REPORT_SIZE>;

  /// Loads the ELF, boots the MCU and enumerates it. Throws std::runtime_error
  /// naming the step that failed (missing ELF, no attach, a stalled request).
  AvrRig(const DeviceModel& model, Options options);
  ~AvrRig();
  AvrRig(const AvrRig&) = delete;
  AvrRig& operator=(const AvrRig&) = delete;

  static constexpr std::uint32_t kCpuHz = 16000000;
  static constexpr std::uint32_t kCyclesPerUs = kCpuHz / 1000000;

  /// What enumeration read from the device.
  struct Identity {
    std::uint16_t vid = 0, pid = 0;
    std::string manufacturer, product, serial;
    std::vector<std::uint8_t> report_descriptor;
    std::vector<std::uint8_t> device_descriptor;
    std::vector<std::uint8_t> configuration;
  };
  const Identity& identity() const { return identity_; }
  /// The firmware enumerated as the vendor-class rig (1209:4853, built with
  /// HAPTICRIG_AVR_USB_CLASS=vendor): no HID requests; the DESCRIPTION is the
  /// vendor control request.
  bool vendor_class() const { return identity_.pid == HR_USB_PID_VENDOR; }

  /// GET_REPORT(feature, DESCRIPTION) on endpoint 0 (vendor class:
  /// GET_DESCRIPTION, bmRequestType 0xC1); false if stalled.
  bool ReadDescription(std::uint8_t out[HR_REPORT_SIZE]);
  /// Writes one report to the interrupt OUT endpoint (retried while the
  /// firmware NAKs, up to 2 ms of device time); false if never accepted.
  bool WriteCommand(const std::uint8_t* frame, std::size_t n);
  /// Runs until the host's next IN poll returns a STATE report, at most
  /// max_us of device time; false if none came.
  bool RunUntilState(Report* out, std::uint64_t max_us = 5000);
  /// Runs duration_us of device time, collecting the STATE reports the host polls.
  void RunFor(std::uint64_t duration_us, std::vector<Report>* states);
  /// Runs, without reading the IN endpoint, until duration_us after the last
  /// WriteCommand (a host that has gone: cable out). No-op if already later.
  void RunUntilAfterLastCommand(std::uint64_t duration_us);
  void SetEmergencyStop(bool active);
  /// Moves the encoder by `counts` on top of the plant (as if the handle were
  /// pushed), at one transition every interval_cycles; returns at once, the
  /// edges are driven while the MCU runs.
  void PushEncoder(std::int64_t counts, std::uint32_t interval_cycles);

  /// Device time [µs] and cycles since reset.
  std::uint64_t cycles() const;
  double time_us() const { return static_cast<double>(cycles()) / kCyclesPerUs; }

  /// At the pins now.
  struct Pins {
    std::uint16_t pwm_duty = 0;  ///< OCR1A
    std::uint16_t pwm_top = 0;   ///< ICR1
    bool pwm_enabled = false;    ///< OC1A connected (COM1A1) and PB5 an output
    bool dir_positive = false;   ///< PB4
    double force_N = 0.0;        ///< what the H-bridge drives
  };
  Pins pins() const;
  /// The firmware's own state, read from its RAM (g_fw, located by the ELF's
  /// symbol table and the firmware's hr_avr_fw_layout table).
  struct FirmwareView {
    hr_counters commands{};
    std::uint32_t last_host_sequence = 0;
    std::int16_t requested_units = 0;
    bool enabled = false;
    bool watchdog_tripped = false;
    std::int16_t output_units = 0;
    std::uint32_t next_state_sequence = 0;
  };
  FirmwareView firmware() const;
  /// Runs in steps of step_cycles until pred(pins()) holds, at most max_cycles;
  /// returns the cycles run, or max_cycles + 1 if it never held.
  std::uint64_t RunUntilPins(const std::function<bool(const Pins&)>& pred,
                             std::uint64_t max_cycles, std::uint32_t step_cycles = 4);

  /// Cycle counts gathered while running.
  struct Metrics {
    std::uint64_t ticks = 0;            ///< tick ISRs seen (PF0 pulses)
    std::uint64_t tick_cycles_max = 0;  ///< longest PF0 pulse
    std::uint64_t tick_cycles_sum = 0;
    std::uint64_t busy_cycles = 0;      ///< CPU not sleeping
    std::uint64_t run_cycles = 0;       ///< all cycles run
    std::uint64_t edges_sent = 0;       ///< quadrature transitions driven
    std::uint64_t states_polled = 0;    ///< STATE reports the host read
    std::uint64_t in_naks = 0;          ///< IN polls with nothing ready
    std::uint16_t min_stack_pointer = 0xFFFF;  ///< lowest SP seen (RAM ends at 0x0AFF)
    /// Cycles from the start of the last tick ISR to its STATE being read.
    std::uint64_t last_tick_to_read_cycles = 0;
  };
  const Metrics& metrics() const { return metrics_; }
  void ResetMetrics();
  avr_t* simulator() { return avr_; }  ///< the simavr instance (for tracing)
  /// The plant behind the pins.
  const Plant& plant() const { return *plant_; }
  /// Plant encoder count minus firmware count now (edges not yet delivered).
  std::int64_t encoder_lag_counts() const;
  /// Bytes between the end of static RAM and the deepest stack seen.
  std::int64_t stack_margin_bytes() const {
    return static_cast<std::int64_t>(metrics_.min_stack_pointer) - bss_end_;
  }
  /// Cycle at which the last WriteCommand was accepted.
  std::uint64_t last_command_cycle() const { return last_command_cycle_; }

 private:
  void Boot();
  void Enumerate();
  void RunCycles(std::uint64_t n);
  void StepOnce();
  int ControlIn(std::uint8_t request_type, std::uint8_t request, std::uint16_t value,
                std::uint16_t index, std::uint16_t length, std::uint8_t* out);
  bool ControlNoData(std::uint8_t request_type, std::uint8_t request, std::uint16_t value,
                     std::uint16_t index);
  std::string ReadString(std::uint8_t index);
  bool PollIn(Report* out);
  void DriveEdge(int direction);
  std::uint32_t bss_end_ = 0;  // __bss_end / _end: top of static RAM

  static std::uint64_t OnSubstep(avr_t* avr, std::uint64_t when, void* self);
  static std::uint64_t OnEdge(avr_t* avr, std::uint64_t when, void* self);
  static void OnTickPin(avr_irq_t* irq, std::uint32_t value, void* self);

  Options options_;
  DeviceModel model_;
  avr_t* avr_ = nullptr;
  std::unique_ptr<Plant> plant_;
  Identity identity_;
  hr_description_report description_{};
  double full_scale_N_ = 0.0;
  std::uint32_t fw_addr_ = 0;
  std::array<std::uint8_t, 9> layout_{};
  avr_irq_t* pin_a_ = nullptr;
  avr_irq_t* pin_b_ = nullptr;
  avr_irq_t* pin_estop_ = nullptr;
  std::uint8_t ab_ = 3;            // levels driven: (A << 1) | B
  std::int64_t edge_count_ = 0;    // count the driven edges represent
  std::int64_t edge_target_ = 0;   // plant count (+ pushed offset) to reach
  std::int64_t pushed_counts_ = 0; // PushEncoder offsets
  std::uint32_t push_interval_ = 0;  // PushEncoder edge interval (0: none)
  std::uint32_t edge_interval_ = 0;
  bool edge_timer_armed_ = false;
  std::uint32_t substep_cycles_ = 0;
  std::uint64_t tick_start_cycle_ = 0;
  std::uint64_t last_tick_start_cycle_ = 0;
  std::uint64_t last_command_cycle_ = 0;
  Metrics metrics_{};
};

}  // namespace hapticrig::testing
