#pragma once
/// @file
/// The transport layer of a rig: it moves the 64-byte reports of the rig
/// protocol (rig/protocol.md) and knows nothing of forces or samples.
/// hidapi (HidReportTransport, hid_device.h) and libusb (UsbReportTransport,
/// usb_device.h) implement it; RigDevice (rig_device.h) runs the device
/// lifecycle and the protocol over either.
///
/// Return values follow hidapi's hid_read_timeout: a positive byte count for
/// a report, 0 for "no report yet" (not an error), < 0 for an error, whose
/// kind (error_status(): kDisconnected or kProtocolError) and text
/// (error_text()) the transport keeps. ReadReport and WriteReport are
/// noexcept and allocate nothing (they run in the tick).
#include <cstddef>
#include <cstdint>
#include <string>

#include "hapticrig/device/device.h"

namespace hapticrig {

class ReportTransport {
 public:
  virtual ~ReportTransport() = default;
  /// Opens the link to the rig and reads its DESCRIPTION report into
  /// `description` (at most `capacity` bytes). Returns its length. Throws
  /// std::runtime_error saying what is wrong and what to do.
  virtual std::size_t Open(std::uint8_t* description, std::size_t capacity) = 0;
  /// The rig's serial as the description states it, when the URI named none.
  virtual void LearnSerial(const std::string& serial) = 0;
  /// One STATE report into `buffer`: its length (> 0), 0 when none arrived
  /// within `timeout_ms` (0: do not wait), < 0 on error.
  virtual int ReadReport(std::uint8_t* buffer, std::size_t capacity, int timeout_ms) noexcept = 0;
  /// One COMMAND report: `length` once handed to the link, < 0 on error.
  /// `wait_ms` > 0: wait up to that long until it has left (used on shutdown).
  virtual int WriteReport(const std::uint8_t* report, std::size_t length, int wait_ms) noexcept = 0;
  /// Closes the link (idempotent).
  virtual void Close() noexcept = 0;
  /// What the last error was: kDisconnected (the rig is gone) or kProtocolError.
  virtual IoStatus error_status() const noexcept = 0;
  /// Why ("" if the transport has nothing to add); valid until the next call.
  virtual const char* error_text() const noexcept = 0;
  virtual bool is_open() const noexcept = 0;
  /// The rig's URI (with its serial once known), e.g. hid://1209:4852/EMU0001.
  virtual std::string uri() const = 0;
  virtual const char* kind() const noexcept = 0;  ///< "hid" or "usb"
  virtual std::string name() const = 0;           ///< for DeviceInfo::name
  /// How the DESCRIPTION report travels, for messages ("description feature report").
  virtual const char* description_source() const noexcept = 0;
};

}  // namespace hapticrig
