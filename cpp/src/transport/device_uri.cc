#include "hapticrig/transport/device_uri.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "hapticrig/common/check.h"

namespace hapticrig {

DeviceUri DeviceUri::Parse(const std::string& text) {
  DeviceUri uri;
  uri.text = text;
  const auto sep = text.find("://");
  if (sep == std::string::npos || sep == 0) {
    ThrowInvalid("device URI '", text, "' has no scheme; expected e.g. sim://phantom, ",
                 "sim://FILE.json or hid://VID:PID");
  }
  if (text.find('\0') != std::string::npos) {  // the OS would see a different file name
    ThrowInvalid("device URI '", text.substr(0, text.find('\0')), "...' contains a NUL byte");
  }
  uri.scheme = text.substr(0, sep);
  for (char& ch : uri.scheme) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  const std::string rest = text.substr(sep + 3);
  const auto q = rest.find('?');
  uri.target = rest.substr(0, q);
  if (q == std::string::npos) return uri;
  const std::string query = rest.substr(q + 1);
  std::size_t start = 0;
  while (start <= query.size()) {
    auto end = query.find('&', start);
    if (end == std::string::npos) end = query.size();
    const std::string item = query.substr(start, end - start);
    if (!item.empty()) {
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0) {
        ThrowInvalid("device URI '", text, "': query item '", item, "' is not key=value");
      }
      uri.query.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    }
    start = end + 1;
  }
  return uri;
}

double ParseUriNumber(const std::string& key, const std::string& value, const std::string& uri) {
  const char* begin = value.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  if (value.empty() || end != begin + value.size() || errno == ERANGE || !std::isfinite(v)) {
    ThrowInvalid("device URI '", uri, "': value '", value, "' of key '", key,
                 "' is not a finite number");
  }
  return v;
}

}  // namespace hapticrig
