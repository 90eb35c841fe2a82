#pragma once
// Helpers shared by the libFuzzer targets of tests/fuzz: an invariant check
// that aborts (so libFuzzer keeps the input), and a scratch file that holds
// the current input for the parsers that read a path.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace hapticrig::fuzz {

inline void Check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz invariant violated: %s\n", what);
    std::abort();
  }
}

/// Writes the input to a per-process file under TMPDIR (default /tmp) and
/// returns its path; the same file is rewritten for every input.
inline const std::string& WriteScratch(const std::uint8_t* data, std::size_t size,
                                       const char* suffix) {
  static const std::string path = [suffix] {
    const char* dir = std::getenv("TMPDIR");
    return std::string(dir != nullptr && *dir != '\0' ? dir : "/tmp") + "/hapticrig-fuzz-" +
           std::to_string(::getpid()) + suffix;
  }();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  Check(f != nullptr, "cannot create the scratch file");
  if (size > 0) Check(std::fwrite(data, 1, size, f) == size, "short write to the scratch file");
  std::fclose(f);
  return path;
}

/// True if `text` contains `part`.
inline bool Names(const char* text, const std::string& part) {
  return std::string(text).find(part) != std::string::npos;
}

}  // namespace hapticrig::fuzz
