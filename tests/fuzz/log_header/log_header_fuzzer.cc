// libFuzzer target for the C++ log header reader, ReadLogHeader (the first
// line "HAPTICRIG-LOG 1 header_bytes=N ..." then N bytes of JSON). The log
// records themselves are read only by Python (hapticrig.logfile), which
// tests/python/reliability/test_readers.py covers with hypothesis.
// Invariants: any bytes either give a JSON header or throw
// std::runtime_error whose message names the file; no other exception, no
// crash, no allocation beyond the file's own size.
#include <cstdint>
#include <stdexcept>
#include <string>

#include "../fuzz_check.h"
#include "hapticrig/logging/log_writer.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = hapticrig::fuzz::WriteScratch(data, size, ".hrlog");
  try {
    const nlohmann::json header = hapticrig::ReadLogHeader(path);
    (void)header.dump();
  } catch (const std::runtime_error& e) {
    hapticrig::fuzz::Check(hapticrig::fuzz::Names(e.what(), path),
                           "a log-header error does not name the file");
  }
  return 0;
}
