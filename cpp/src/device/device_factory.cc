#include "hapticrig/device/device_factory.h"

#include <map>
#include <mutex>
#include <sstream>

#include "hapticrig/common/check.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {

namespace {

struct TransportRegistry {
  std::mutex mutex;
  std::map<std::string, TransportFactory> factories;
};

TransportRegistry& Registry() {
  static TransportRegistry* registry = [] {
    auto* r = new TransportRegistry;
    r->factories["sim"] = [](const DeviceUri& uri, const DeviceOpenOptions& options) {
      return std::unique_ptr<Device>(OpenSimDevice(uri, options.calibration_dir));
    };
    return r;
  }();
  return *registry;
}

}  // namespace

void RegisterTransport(const std::string& scheme, TransportFactory factory) {
  if (scheme.empty()) ThrowInvalid("RegisterTransport: the scheme must be non-empty");
  if (!factory) ThrowInvalid("RegisterTransport: the factory for '", scheme, "' is empty");
  auto& r = Registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  r.factories[scheme] = std::move(factory);
}

std::vector<std::string> RegisteredTransports() {
  auto& r = Registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  std::vector<std::string> out;
  for (const auto& kv : r.factories) out.push_back(kv.first);
  return out;
}

std::unique_ptr<Device> OpenDevice(const std::string& uri, const DeviceOpenOptions& options) {
  const std::string text = uri.find("://") == std::string::npos ? "sim://" + uri : uri;
  const DeviceUri parsed = DeviceUri::Parse(text);
  TransportFactory factory;
  {
    auto& r = Registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    const auto it = r.factories.find(parsed.scheme);
    if (it == r.factories.end()) {
      std::ostringstream names;
      for (const auto& kv : r.factories) names << (names.tellp() > 0 ? ", " : "") << kv.first;
      ThrowInvalid("device URI '", uri, "': unknown scheme '", parsed.scheme,
                   "'; registered transports: ", names.str());
    }
    factory = it->second;
  }
  return factory(parsed, options);
}

}  // namespace hapticrig
