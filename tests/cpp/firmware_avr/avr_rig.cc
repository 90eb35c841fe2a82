#include "avr_rig.h"

#include <sys/stat.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

extern "C" {
#include <avr_ioport.h>
#include <avr_usb.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_io.h>
}

namespace hapticrig::testing {
namespace {

// ATmega32u4 data-space addresses (avr/iom32u4.h; I/O registers + 0x20).
constexpr std::uint16_t kPortB = 0x25, kDdrB = 0x24;
constexpr std::uint16_t kTccr1A = 0x80, kIcr1 = 0x86, kOcr1A = 0x88;
constexpr std::uint16_t kUdcon = 0xE0, kUdien = 0xE2;
constexpr std::uint8_t kPB4 = 4, kPB5 = 5, kCom1A1 = 7;

std::string StepError(const std::string& step) {
  return "AVR rig: " + step;
}

void SleepNoWait(avr_t*, avr_cycle_count_t) {}  // simulated time only: never wait on the wall clock

avr_cycle_count_t Noop(avr_t*, avr_cycle_count_t, void*) { return 0; }

}  // namespace

AvrRig::AvrRig(const DeviceModel& model, Options options)
    : options_(std::move(options)), model_(model) {
  struct stat st{};
  if (options_.elf_path.empty() || stat(options_.elf_path.c_str(), &st) != 0) {
    throw std::runtime_error(StepError("firmware ELF '" + options_.elf_path +
                                       "' not found; build it with the firmware target "
                                       "(cmake --build BUILD --target hapticrig_avr32u4_firmware)"));
  }
  if (options_.substeps_per_period < 1) {
    throw std::invalid_argument(StepError("substeps_per_period must be >= 1, got " +
                                          std::to_string(options_.substeps_per_period)));
  }
  elf_firmware_t fw;
  std::memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(options_.elf_path.c_str(), &fw) != 0) {
    throw std::runtime_error(StepError("simavr cannot read the ELF '" + options_.elf_path + "'"));
  }
  avr_ = avr_make_mcu_by_name("atmega32u4");
  if (avr_ == nullptr) throw std::runtime_error(StepError("simavr has no atmega32u4 core"));
  avr_init(avr_);
  avr_->frequency = kCpuHz;
  avr_->log = LOG_ERROR;
  avr_->sleep = SleepNoWait;
  avr_load_firmware(avr_, &fw);
  for (std::uint32_t i = 0; i < fw.symbolcount; ++i) {
    const char* name = fw.symbol[i]->symbol;
    if (std::strcmp(name, "g_fw") == 0) fw_addr_ = fw.symbol[i]->addr & 0xFFFFu;
    if (std::strcmp(name, "__bss_end") == 0 || std::strcmp(name, "_end") == 0) {
      bss_end_ = std::max(bss_end_, fw.symbol[i]->addr & 0xFFFFu);
    }
    if (std::strcmp(name, "hr_avr_fw_layout") == 0) {
      for (std::size_t k = 0; k < layout_.size(); ++k) layout_[k] = avr_->flash[fw.symbol[i]->addr + k];
    }
    std::free(fw.symbol[i]);
  }
  std::free(fw.symbol);
  std::free(fw.flash);
  std::free(fw.eeprom);
  if (fw_addr_ == 0 || layout_[0] == 0) {
    throw std::runtime_error(StepError("the ELF has no g_fw / hr_avr_fw_layout symbols: not the "
                                       "hapticrig ATmega32u4 firmware?"));
  }

  pin_a_ = avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ('D'), 1);
  pin_b_ = avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ('D'), 0);
  pin_estop_ = avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ('D'), 4);
  avr_raise_irq(pin_a_, 1);  // encoder at rest on state 11 (what the pull-ups read)
  avr_raise_irq(pin_b_, 1);
  avr_raise_irq(pin_estop_, 0);  // loop closed: no stop
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ('F'), 0), OnTickPin, this);

  PlantParameters p = PlantParameters::FromModel(model_);
  p.T_s = model_.T_s / options_.substeps_per_period;
  p.x0_m = options_.x0_m;
  plant_ = std::make_unique<Plant>(p);
  substep_cycles_ = static_cast<std::uint32_t>(std::lround(p.T_s * kCpuHz));

  Boot();
  // The handle sits at x0: walk the encoder there (before the bus is busy,
  // at one edge per 50 us), so the board counts from the plant's zero.
  const std::int64_t start_counts = plant_->encoder_counts();
  while (edge_count_ != start_counts) {
    DriveEdge(start_counts > edge_count_ ? 1 : -1);
    RunCycles(800);
  }
  Enumerate();
  std::uint8_t d[HR_REPORT_SIZE];
  if (!ReadDescription(d) || hr_decode_description(d, HR_REPORT_SIZE, &description_) != HR_OK) {
    throw std::runtime_error(StepError("the DESCRIPTION feature report is missing or invalid"));
  }
  full_scale_N_ = description_.max_force_units * hr_newtons_per_unit(&description_);
  const double firmware_delta_m = hr_metres_per_count(&description_);
  if (std::fabs(firmware_delta_m - model_.delta_m) > 1e-3 * model_.delta_m) {
    throw std::invalid_argument(StepError(
        "the firmware's encoder is " + std::to_string(firmware_delta_m * 1e6) +
        " um per count but the plant model's delta is " + std::to_string(model_.delta_m * 1e6) +
        " um; build the firmware with HAPTICRIG_AVR_PICOMETRES_PER_COUNT matching the model"));
  }
  avr_cycle_timer_register(avr_, substep_cycles_, OnSubstep, this);  // the plant's clock starts
}

AvrRig::~AvrRig() {
  if (avr_ != nullptr) {
    avr_terminate(avr_);
    std::free(avr_);
  }
}

std::uint64_t AvrRig::cycles() const { return avr_->cycle; }

void AvrRig::RunCycles(std::uint64_t n) {
  const avr_cycle_count_t end = avr_->cycle + n;
  avr_cycle_timer_register(avr_, n, Noop, this);  // so a sleeping CPU wakes the loop at `end`
  while (avr_->cycle < end) {
    const avr_cycle_count_t c0 = avr_->cycle;
    const int before = avr_->state;
    const int s = avr_run(avr_);
    if (before == cpu_Running) metrics_.busy_cycles += avr_->cycle - c0;
    const std::uint16_t sp = static_cast<std::uint16_t>(avr_->data[0x5D] | (avr_->data[0x5E] << 8));
    if (sp < metrics_.min_stack_pointer && sp > 0x100) metrics_.min_stack_pointer = sp;
    if (s == cpu_Done || s == cpu_Crashed) {
      throw std::runtime_error(StepError("the firmware stopped (simavr state " + std::to_string(s) +
                                         ") at cycle " + std::to_string(avr_->cycle)));
    }
  }
  metrics_.run_cycles += n;
}

void AvrRig::Boot() {
  // Until the firmware has attached (UDCON.DETACH cleared) and enabled the
  // end-of-reset interrupt.
  for (int i = 0; i < 200; ++i) {
    RunCycles(1600);  // 100 µs
    if ((avr_->data[kUdcon] & 1u) == 0 && (avr_->data[kUdien] & (1u << 3))) {
      // simavr drives an input high when the firmware enables its pull-up;
      // what is wired to the pins drives them again: the encoder where it
      // was (11, no edge), the e-stop loop closed (low).
      avr_raise_irq(pin_a_, (ab_ >> 1) & 1u);
      avr_raise_irq(pin_b_, ab_ & 1u);
      avr_raise_irq(pin_estop_, 0);
      return;
    }
  }
  throw std::runtime_error(StepError("the firmware did not attach to USB within 20 ms"));
}

int AvrRig::ControlIn(std::uint8_t request_type, std::uint8_t request, std::uint16_t value,
                      std::uint16_t index, std::uint16_t length, std::uint8_t* out) {
  std::uint8_t setup[8] = {request_type, request,
                           static_cast<std::uint8_t>(value & 0xFF), static_cast<std::uint8_t>(value >> 8),
                           static_cast<std::uint8_t>(index & 0xFF), static_cast<std::uint8_t>(index >> 8),
                           static_cast<std::uint8_t>(length & 0xFF), static_cast<std::uint8_t>(length >> 8)};
  avr_io_usb pkt{0, sizeof setup, setup};
  if (avr_ioctl(avr_, AVR_IOCTL_USB_SETUP, &pkt) != 0) return -1;
  std::uint8_t buf[64];
  int got = -1;
  for (int i = 0; i < 400 && got < 0; ++i) {  // 2.5 ms
    RunCycles(100);
    avr_io_usb in{0, sizeof buf, buf};
    const int r = avr_ioctl(avr_, AVR_IOCTL_USB_READ, &in);
    if (r == AVR_IOCTL_USB_STALL) return -1;
    if (r == 0) got = static_cast<int>(in.sz);
  }
  if (got < 0) return -1;
  std::memcpy(out, buf, static_cast<std::size_t>(got));
  // Status stage: a zero-length OUT.
  for (int i = 0; i < 400; ++i) {
    avr_io_usb zlp{0, 0, buf};
    if (avr_ioctl(avr_, AVR_IOCTL_USB_WRITE, &zlp) == 0) {
      RunCycles(200);
      return got;
    }
    RunCycles(100);
  }
  return -1;
}

bool AvrRig::ControlNoData(std::uint8_t request_type, std::uint8_t request, std::uint16_t value,
                           std::uint16_t index) {
  std::uint8_t setup[8] = {request_type, request,
                           static_cast<std::uint8_t>(value & 0xFF), static_cast<std::uint8_t>(value >> 8),
                           static_cast<std::uint8_t>(index & 0xFF), static_cast<std::uint8_t>(index >> 8),
                           0, 0};
  avr_io_usb pkt{0, sizeof setup, setup};
  if (avr_ioctl(avr_, AVR_IOCTL_USB_SETUP, &pkt) != 0) return false;
  std::uint8_t buf[64];
  for (int i = 0; i < 400; ++i) {
    RunCycles(100);
    avr_io_usb in{0, sizeof buf, buf};
    const int r = avr_ioctl(avr_, AVR_IOCTL_USB_READ, &in);
    if (r == AVR_IOCTL_USB_STALL) return false;
    if (r == 0) {  // the zero-length status packet
      RunCycles(200);
      return in.sz == 0;
    }
  }
  return false;
}

std::string AvrRig::ReadString(std::uint8_t index) {
  std::uint8_t buf[64];
  const int n = ControlIn(0x80, 6, static_cast<std::uint16_t>(0x0300 | index), 0x0409, 255, buf);
  if (n < 2 || buf[1] != 3) {
    throw std::runtime_error(StepError("string descriptor " + std::to_string(index) + " failed"));
  }
  std::string s;
  for (int i = 2; i + 1 < n && i < buf[0]; i += 2) s += static_cast<char>(buf[i]);
  return s;
}

void AvrRig::Enumerate() {
  if (avr_ioctl(avr_, AVR_IOCTL_USB_RESET, nullptr) != 0) {
    throw std::runtime_error(StepError("USB bus reset ioctl failed"));
  }
  RunCycles(1600);
  std::uint8_t buf[64];
  // As Linux does: the first 64 bytes of the device descriptor at address 0.
  int n = ControlIn(0x80, 6, 0x0100, 0, 64, buf);
  if (n != 18 || buf[0] != 18 || buf[1] != 1) {
    throw std::runtime_error(StepError("GET_DESCRIPTOR(device) failed (got " + std::to_string(n) +
                                       " bytes)"));
  }
  identity_.device_descriptor.assign(buf, buf + 18);
  identity_.vid = static_cast<std::uint16_t>(buf[8] | (buf[9] << 8));
  identity_.pid = static_cast<std::uint16_t>(buf[10] | (buf[11] << 8));
  const std::uint8_t max_packet0 = buf[7];
  if (max_packet0 != 64) throw std::runtime_error(StepError("bMaxPacketSize0 is not 64"));
  if (!ControlNoData(0x00, 5, 1, 0)) throw std::runtime_error(StepError("SET_ADDRESS stalled"));
  n = ControlIn(0x80, 6, 0x0200, 0, 9, buf);
  if (n != 9 || buf[1] != 2) throw std::runtime_error(StepError("GET_DESCRIPTOR(config, 9) failed"));
  const std::uint16_t total = static_cast<std::uint16_t>(buf[2] | (buf[3] << 8));
  n = ControlIn(0x80, 6, 0x0200, 0, total, buf);
  if (n != total) throw std::runtime_error(StepError("GET_DESCRIPTOR(config) failed"));
  identity_.configuration.assign(buf, buf + n);
  identity_.manufacturer = ReadString(1);
  identity_.product = ReadString(2);
  identity_.serial = ReadString(3);
  if (!ControlNoData(0x00, 9, 1, 0)) throw std::runtime_error(StepError("SET_CONFIGURATION stalled"));
  if (vendor_class()) return;  // no HID class requests: libusb claims the interface
  if (!ControlNoData(0x21, 0x0A, 0, 0)) throw std::runtime_error(StepError("SET_IDLE stalled"));
  n = ControlIn(0x81, 6, 0x2200, 0, 255, buf);
  if (n <= 0) throw std::runtime_error(StepError("GET_DESCRIPTOR(HID report) failed"));
  identity_.report_descriptor.assign(buf, buf + n);
}

bool AvrRig::ReadDescription(std::uint8_t out[HR_REPORT_SIZE]) {
  if (vendor_class()) {  // the vendor request GET_DESCRIPTION (rig/protocol.md)
    return ControlIn(0xC1, HR_USB_REQUEST_GET_DESCRIPTION, 0, 0, HR_REPORT_SIZE, out) ==
           static_cast<int>(HR_REPORT_SIZE);
  }
  return ControlIn(0xA1, 1, 0x0300 | HR_REPORT_ID_DESCRIPTION, 0, HR_REPORT_SIZE, out) ==
         static_cast<int>(HR_REPORT_SIZE);
}

bool AvrRig::PollIn(Report* out) {
  std::uint8_t buf[64];
  avr_io_usb in{0x81, sizeof buf, buf};
  const int r = avr_ioctl(avr_, AVR_IOCTL_USB_READ, &in);
  if (r != 0 || in.sz == 0) {
    ++metrics_.in_naks;
    return false;
  }
  if (in.sz != HR_REPORT_SIZE) {
    throw std::runtime_error(StepError("the IN endpoint gave " + std::to_string(in.sz) +
                                       " bytes, not one 64-byte report"));
  }
  std::memcpy(out->data(), buf, HR_REPORT_SIZE);
  ++metrics_.states_polled;
  metrics_.last_tick_to_read_cycles = avr_->cycle - last_tick_start_cycle_;
  return true;
}

bool AvrRig::WriteCommand(const std::uint8_t* frame, std::size_t n) {
  std::uint8_t buf[64];
  const std::size_t len = n < sizeof buf ? n : sizeof buf;
  std::memcpy(buf, frame, len);
  for (int i = 0; i < 32; ++i) {
    avr_io_usb out{2, static_cast<std::uint32_t>(len), buf};
    if (avr_ioctl(avr_, AVR_IOCTL_USB_WRITE, &out) == 0) {
      last_command_cycle_ = avr_->cycle;
      return true;
    }
    RunCycles(options_.in_poll_interval_cycles);
  }
  return false;
}

bool AvrRig::RunUntilState(Report* out, std::uint64_t max_us) {
  const std::uint64_t end = avr_->cycle + max_us * kCyclesPerUs;
  while (avr_->cycle < end) {
    RunCycles(options_.in_poll_interval_cycles);
    if (PollIn(out)) return true;
  }
  return false;
}

void AvrRig::RunFor(std::uint64_t duration_us, std::vector<Report>* states) {
  const std::uint64_t end = avr_->cycle + duration_us * kCyclesPerUs;
  while (avr_->cycle < end) {
    const std::uint64_t step = std::min<std::uint64_t>(options_.in_poll_interval_cycles, end - avr_->cycle);
    RunCycles(step);
    Report r;
    if (PollIn(&r) && states != nullptr) states->push_back(r);
  }
}

void AvrRig::RunUntilAfterLastCommand(std::uint64_t duration_us) {
  const std::uint64_t end = last_command_cycle_ + duration_us * kCyclesPerUs;
  if (avr_->cycle < end) RunCycles(end - avr_->cycle);
}

void AvrRig::SetEmergencyStop(bool active) { avr_raise_irq(pin_estop_, active ? 1 : 0); }

AvrRig::Pins AvrRig::pins() const {
  Pins p;
  p.pwm_duty = static_cast<std::uint16_t>(avr_->data[kOcr1A] | (avr_->data[kOcr1A + 1] << 8));
  p.pwm_top = static_cast<std::uint16_t>(avr_->data[kIcr1] | (avr_->data[kIcr1 + 1] << 8));
  p.pwm_enabled = (avr_->data[kTccr1A] & (1u << kCom1A1)) && (avr_->data[kDdrB] & (1u << kPB5));
  p.dir_positive = (avr_->data[kPortB] & (1u << kPB4)) != 0;
  if (p.pwm_enabled && p.pwm_top > 0) {
    const double duty = std::min(1.0, static_cast<double>(p.pwm_duty) / p.pwm_top);
    p.force_N = (p.dir_positive ? 1.0 : -1.0) * duty * full_scale_N_;
  }
  return p;
}

AvrRig::FirmwareView AvrRig::firmware() const {
  auto u8 = [&](std::uint32_t off) { return avr_->data[fw_addr_ + off]; };
  auto u16 = [&](std::uint32_t off) {
    return static_cast<std::uint16_t>(u8(off) | (u8(off + 1) << 8));
  };
  auto u32 = [&](std::uint32_t off) {
    return static_cast<std::uint32_t>(u16(off) | (static_cast<std::uint32_t>(u16(off + 2)) << 16));
  };
  const std::uint32_t int_size = layout_[8];
  auto as_int = [&](std::uint32_t off) { return int_size == 2 ? u16(off) != 0 : u8(off) != 0; };
  FirmwareView v;
  // hr_rx begins with hr_counters: uint32 received, accepted, rejected[N], rejected_total, lost.
  std::uint32_t off = layout_[1];
  v.commands.received = u32(off);
  v.commands.accepted = u32(off + 4);
  for (std::uint32_t i = 0; i < HR_REASON_COUNT; ++i) v.commands.rejected[i] = u32(off + 8 + 4 * i);
  v.commands.rejected_total = u32(off + 8 + 4 * HR_REASON_COUNT);
  v.commands.lost = u32(off + 12 + 4 * HR_REASON_COUNT);
  v.last_host_sequence = u32(layout_[2]);
  v.requested_units = static_cast<std::int16_t>(u16(layout_[3]));
  v.enabled = as_int(layout_[4]);
  v.watchdog_tripped = as_int(layout_[5]);
  v.output_units = static_cast<std::int16_t>(u16(layout_[6]));
  v.next_state_sequence = u32(layout_[7]);
  return v;
}

void AvrRig::ResetMetrics() { metrics_ = Metrics{}; }

std::int64_t AvrRig::encoder_lag_counts() const {
  return plant_->encoder_counts() + pushed_counts_ - edge_count_;
}

std::uint64_t AvrRig::RunUntilPins(const std::function<bool(const Pins&)>& pred,
                                   std::uint64_t max_cycles, std::uint32_t step_cycles) {
  std::uint64_t run = 0;
  while (run <= max_cycles) {
    if (pred(pins())) return run;
    RunCycles(step_cycles);
    run += step_cycles;
  }
  return max_cycles + 1;
}

void AvrRig::PushEncoder(std::int64_t counts, std::uint32_t interval_cycles) {
  pushed_counts_ += counts;
  edge_target_ += counts;
  push_interval_ = interval_cycles;
  edge_interval_ = interval_cycles;
  if (!edge_timer_armed_) {
    edge_timer_armed_ = true;
    avr_cycle_timer_register(avr_, edge_interval_, OnEdge, this);
  }
}

// One x4 transition: forward 00 -> 01 -> 11 -> 10 -> 00 on (A << 1) | B.
void AvrRig::DriveEdge(int direction) {
  static const std::uint8_t kForward[4] = {1, 3, 0, 2};   // next state after s, counting up
  static const std::uint8_t kBackward[4] = {2, 0, 3, 1};  // counting down
  const std::uint8_t next = direction > 0 ? kForward[ab_] : kBackward[ab_];
  const std::uint8_t changed = next ^ ab_;
  ab_ = next;
  if (changed & 2u) avr_raise_irq(pin_a_, (next >> 1) & 1u);
  if (changed & 1u) avr_raise_irq(pin_b_, next & 1u);
  edge_count_ += direction;
  ++metrics_.edges_sent;
}

avr_cycle_count_t AvrRig::OnEdge(avr_t*, avr_cycle_count_t when, void* self_ptr) {
  auto* self = static_cast<AvrRig*>(self_ptr);
  const std::int64_t pending = self->edge_target_ - self->edge_count_;
  if (pending == 0) {
    self->edge_timer_armed_ = false;
    return 0;
  }
  self->DriveEdge(pending > 0 ? 1 : -1);
  if (self->edge_target_ == self->edge_count_) {
    self->edge_timer_armed_ = false;
    return 0;
  }
  self->edge_timer_armed_ = true;
  return when + self->edge_interval_;
}

// Every substep: the force at the pins is held on the plant for the next
// substep; the edges to the plant's new count are spread over it.
avr_cycle_count_t AvrRig::OnSubstep(avr_t* avr, avr_cycle_count_t when, void* self_ptr) {
  auto* self = static_cast<AvrRig*>(self_ptr);
  self->plant_->SetCommand(self->pins().force_N);
  self->plant_->Advance();
  self->edge_target_ = self->plant_->encoder_counts() + self->pushed_counts_;
  const std::int64_t pending = std::llabs(self->edge_target_ - self->edge_count_);
  if (pending > 0) {
    const std::uint64_t spread = self->substep_cycles_ / static_cast<std::uint64_t>(pending);
    const std::uint64_t floor = self->push_interval_ ? self->push_interval_
                                                     : self->options_.min_edge_interval_cycles;
    self->edge_interval_ = static_cast<std::uint32_t>(std::max<std::uint64_t>(spread, floor));
    if (!self->edge_timer_armed_) {
      self->edge_timer_armed_ = true;
      avr_cycle_timer_register(avr, self->edge_interval_ / 2 + 1, OnEdge, self);
    }
  }
  return when + self->substep_cycles_;
}

void AvrRig::OnTickPin(avr_irq_t*, std::uint32_t value, void* self_ptr) {
  auto* self = static_cast<AvrRig*>(self_ptr);
  if (value) {
    self->tick_start_cycle_ = self->avr_->cycle;
    self->last_tick_start_cycle_ = self->avr_->cycle;
    return;
  }
  const std::uint64_t d = self->avr_->cycle - self->tick_start_cycle_;
  ++self->metrics_.ticks;
  self->metrics_.tick_cycles_sum += d;
  self->metrics_.tick_cycles_max = std::max(self->metrics_.tick_cycles_max, d);
}

}  // namespace hapticrig::testing
