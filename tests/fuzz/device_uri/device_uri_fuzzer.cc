// libFuzzer target for device URIs: DeviceUri::Parse, then OpenSimDevice for
// sim:// URIs (query keys -> numbers -> model and plant validation), then a
// few ticks of the simulated device it opened. Invariants:
//  - any string either parses or throws std::invalid_argument quoting the URI;
//  - a parsed URI has a non-empty lower-case scheme, and every query item a
//    non-empty key; the items re-joined give back the text after the '?';
//  - OpenSimDevice throws only std::invalid_argument (the message names the
//    URI or the model file); a device it opens reads finite samples.
// Shipped model names resolve against the repository's calibration/ folder.
#include <cctype>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "../fuzz_check.h"
#include "hapticrig/transport/device_uri.h"
#include "hapticrig/transport/sim_device.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using hapticrig::fuzz::Check;
  const std::string text(reinterpret_cast<const char*>(data), size);
  // Messages are C strings: they can quote the URI only up to a NUL byte.
  const std::string quoted = text.substr(0, text.find('\0'));
  hapticrig::DeviceUri uri;
  try {
    uri = hapticrig::DeviceUri::Parse(text);
  } catch (const std::invalid_argument& e) {
    Check(hapticrig::fuzz::Names(e.what(), "'" + quoted), "a URI error does not quote the URI");
    return 0;
  }
  Check(!uri.scheme.empty(), "empty scheme accepted");
  for (char c : uri.scheme) {
    Check(std::tolower(static_cast<unsigned char>(c)) == static_cast<unsigned char>(c),
          "scheme not lower case");
  }
  const auto q = text.find('?', text.find("://") + 3);
  std::string joined;
  for (const auto& [key, value] : uri.query) {
    Check(!key.empty(), "empty query key accepted");
    joined += (joined.empty() ? "" : "&") + key + "=" + value;
  }
  if (q == std::string::npos) {
    Check(uri.query.empty(), "query items without a '?'");
  } else {
    std::string rest = text.substr(q + 1), squeezed;  // drop empty items ("a=1&&b=2")
    std::size_t start = 0;
    while (start <= rest.size()) {
      auto end = rest.find('&', start);
      if (end == std::string::npos) end = rest.size();
      if (end > start) squeezed += (squeezed.empty() ? "" : "&") + rest.substr(start, end - start);
      start = end + 1;
    }
    Check(joined == squeezed, "query items do not re-join to the query");
  }
  if (uri.scheme != "sim") return 0;
  std::unique_ptr<hapticrig::SimDevice> dev;
  try {
    dev = hapticrig::OpenSimDevice(uri, HAPTICRIG_SOURCE_DIR "/calibration");
  } catch (const std::invalid_argument& e) {
    const std::string target = uri.target.substr(0, uri.target.find('\0'));
    Check(hapticrig::fuzz::Names(e.what(), quoted) || hapticrig::fuzz::Names(e.what(), target),
          "a sim:// error names neither the URI nor the model");
    return 0;
  }
  dev->Configure();
  dev->Activate();
  for (int i = 0; i < 4; ++i) {
    hapticrig::DeviceSample s;
    Check(dev->Read(&s) == hapticrig::IoStatus::kOk, "a simulated device failed to read");
    Check(std::isfinite(s.position_m), "non-finite simulated position");
    dev->Write(0.1);
  }
  dev->Shutdown();
  return 0;
}
