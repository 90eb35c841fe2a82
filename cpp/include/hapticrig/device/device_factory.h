#pragma once
/// @file
/// Opening a device by URI, dispatched on the scheme to a registered transport.
///
/// `sim` is built in. Other transports register a factory with
/// RegisterTransport(). hapticrig_core is a static library, so a
/// self-registering static object in a transport's .cc would be dropped by
/// the linker: a transport instead exposes a function that calls
/// RegisterTransport(), and that function is called from code that is always
/// linked (its binding file's init function, its tests, a program's main).
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/transport/device_uri.h"

namespace hapticrig {

struct DeviceOpenOptions {
  /// Directory of shipped models (calibration/NAME/model.json) used by
  /// sim://NAME; Python passes hapticrig.calibration_dir().
  std::string calibration_dir;
};

using TransportFactory =
    std::function<std::unique_ptr<Device>(const DeviceUri& uri, const DeviceOpenOptions& options)>;

/// Registers (or replaces) the factory for `scheme` (lower case, e.g. "hid").
/// Throws std::invalid_argument for an empty scheme or factory. Thread-safe.
void RegisterTransport(const std::string& scheme, TransportFactory factory);

/// Schemes that OpenDevice accepts, sorted.
std::vector<std::string> RegisteredTransports();

/// Opens the device named by `uri` (unconfigured). A string without "://" is
/// a device model simulated as by sim:// (a shipped name or a .json file).
/// Throws std::invalid_argument for an unknown scheme (listing the registered
/// ones) or whatever the transport throws for a bad URI.
std::unique_ptr<Device> OpenDevice(const std::string& uri,
                                   const DeviceOpenOptions& options = DeviceOpenOptions{});

}  // namespace hapticrig
