#include "hapticrig/logging/log_writer.h"

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {

namespace {

constexpr const char* kMagic = "HAPTICRIG-LOG 1";

double MonotonicS() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

std::string FirstLine(std::size_t header_bytes) {
  return std::string(kMagic) + " header_bytes=" + std::to_string(header_bytes) +
         " record_bytes=" + std::to_string(sizeof(LogRecord)) + "\n";
}

// Writes all of buf at offset; returns bytes written before an error (errno set).
std::size_t PwriteAll(int fd, const char* buf, std::size_t n, std::uint64_t offset) {
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::pwrite(fd, buf + done, n - done, static_cast<off_t>(offset + done));
    if (w < 0) {
      if (errno == EINTR) continue;
      return done;
    }
    if (w == 0) {
      errno = ENOSPC;
      return done;
    }
    done += static_cast<std::size_t>(w);
  }
  return done;
}

}  // namespace

nlohmann::json LogWriterSummary::ToJson() const {
  return {{"records_pushed", records_pushed},   {"records_written", records_written},
          {"ring_dropped", ring_dropped},       {"disk_lost_records", disk_lost_records},
          {"disk_errors", disk_errors},         {"last_disk_error", last_disk_error}};
}

LogWriter::LogWriter(const std::string& path, const nlohmann::json& header,
                     const LogWriterOptions& options)
    : path_(path), options_(options), ring_(options.ring_capacity_records) {
  if (!(options.flush_interval_s > 0.0) || options.flush_interval_s > 0.05) {
    ThrowInvalid("flush_interval_s must be in (0, 0.05] s so a crash loses at most ~50 ms, got ",
                 options.flush_interval_s, " s");
  }
  if (!(options.fsync_interval_s >= 0.0)) {
    ThrowInvalid("fsync_interval_s must be >= 0 s (0 disables), got ", options.fsync_interval_s,
                 " s");
  }
  if (options.header_bytes < 4096) {
    ThrowInvalid("header_bytes must be >= 4096, got ", options.header_bytes);
  }
  if (!header.is_object() && !header.is_null()) {
    ThrowInvalid("log header must be a JSON object, got ", header.type_name());
  }
  header_ = nlohmann::json::object();
  if (header.is_object()) header_ = header;
  header_["schema"] = "hapticrig.log/1";
  header_["byte_order"] = "little";
  header_["record_bytes"] = sizeof(LogRecord);
  header_["header_bytes"] = options.header_bytes;
  header_["fields"] = LogRecordSchema();
  header_["flags"] = LogFlagNames();
  header_["checksum"] = "(0x9E3779B9 + sum_{i=0..22} (2i+1) w_i) mod 2^32, w = uint32 words";
  header_["summary"] = nullptr;

  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    throw std::runtime_error("log: cannot create '" + path + "': " + std::strerror(errno));
  }
  try {
    WriteHeader(header_);
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
  file_offset_ = options.header_bytes;
  rlimit lim;
  if (getrlimit(RLIMIT_FSIZE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
    file_size_limit_ = static_cast<std::uint64_t>(lim.rlim_cur);
  }
  batch_.resize(4096);
  last_sync_s_ = MonotonicS();
  thread_ = std::thread([this] { ThreadMain(); });
}

LogWriter::~LogWriter() {
  try {
    if (fd_ >= 0) Close(nlohmann::json::object());
  } catch (...) {
  }
}

void LogWriter::WriteHeader(const nlohmann::json& header) {
  const std::string first = FirstLine(options_.header_bytes);
  const std::string body = header.dump();
  if (first.size() + body.size() + 1 > options_.header_bytes) {
    throw std::runtime_error("log: header of " + std::to_string(body.size()) +
                             " bytes does not fit header_bytes=" +
                             std::to_string(options_.header_bytes) + "; raise header_bytes");
  }
  std::string block = first + body;
  block.resize(options_.header_bytes - 1, ' ');
  block.push_back('\n');
  if (PwriteAll(fd_, block.data(), block.size(), 0) != block.size()) {
    throw std::runtime_error("log: cannot write the header of '" + path_ +
                             "': " + std::strerror(errno));
  }
}

bool LogWriter::Push(LogRecord record) noexcept {
  SealRecord(&record);
  if (!ring_.TryPush(record)) return false;
  pushed_.store(pushed_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  return true;
}

void LogWriter::ThreadMain() {
  const auto interval = std::chrono::duration<double>(options_.flush_interval_s);
  auto next = std::chrono::steady_clock::now();
  while (!stop_.load(std::memory_order_acquire)) {
    Drain();
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(interval);
    const auto now = std::chrono::steady_clock::now();
    if (next < now) next = now;
    std::this_thread::sleep_until(next);
  }
}

void LogWriter::Drain() {
  for (;;) {
    const std::size_t n = ring_.PopBulk(batch_.data(), batch_.size());
    if (n == 0) break;
    WriteBatch(batch_.data(), n);
    if (n < batch_.size()) break;
  }
  if (options_.fsync_interval_s > 0.0) {
    const double now = MonotonicS();
    if (now - last_sync_s_ >= options_.fsync_interval_s) {
      ::fdatasync(fd_);
      last_sync_s_ = now;
    }
  }
}

void LogWriter::WriteBatch(const LogRecord* records, std::size_t n) {
  std::size_t bytes = n * sizeof(LogRecord);
  bool over_limit = false;
  if (file_size_limit_ > 0 && file_offset_ + bytes > file_size_limit_) {
    // Writing past RLIMIT_FSIZE would raise SIGXFSZ (process-directed, it
    // would kill the loop): stop at the limit as if the disk were full.
    const std::uint64_t room = file_size_limit_ > file_offset_ ? file_size_limit_ - file_offset_ : 0;
    bytes = static_cast<std::size_t>(room / sizeof(LogRecord)) * sizeof(LogRecord);
    over_limit = true;
  }
  std::size_t done =
      bytes ? PwriteAll(fd_, reinterpret_cast<const char*>(records), bytes, file_offset_) : 0;
  if (over_limit && done == bytes) {
    errno = EFBIG;
    bytes = n * sizeof(LogRecord);
  }
  const std::size_t whole = done / sizeof(LogRecord);
  if (done != n * sizeof(LogRecord)) {
    const int err = errno;
    // Keep the file a whole number of records: cut a partly written record.
    if (done % sizeof(LogRecord) != 0) {
      if (::ftruncate(fd_, static_cast<off_t>(file_offset_ + whole * sizeof(LogRecord))) != 0) {
        // The reader ignores a torn last record; the next write overwrites it.
      }
    }
    disk_errors_.fetch_add(1, std::memory_order_relaxed);
    disk_lost_.fetch_add(n - whole, std::memory_order_relaxed);
    last_error_ = std::strerror(err);
  }
  file_offset_ += whole * sizeof(LogRecord);
  written_.fetch_add(whole, std::memory_order_relaxed);
}

LogWriterSummary LogWriter::stats() const {
  LogWriterSummary s;
  s.records_pushed = pushed_.load(std::memory_order_relaxed);
  s.records_written = written_.load(std::memory_order_relaxed);
  s.ring_dropped = ring_.dropped();
  s.disk_lost_records = disk_lost_.load(std::memory_order_relaxed);
  s.disk_errors = disk_errors_.load(std::memory_order_relaxed);
  if (fd_ < 0) s.last_disk_error = last_error_;
  return s;
}

LogWriterSummary LogWriter::Close(const nlohmann::json& summary) {
  if (fd_ < 0) return stats();
  stop_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
  Drain();
  LogWriterSummary s;
  s.records_pushed = pushed_.load();
  s.records_written = written_.load();
  s.ring_dropped = ring_.dropped();
  s.disk_lost_records = disk_lost_.load();
  s.disk_errors = disk_errors_.load();
  s.last_disk_error = last_error_;

  nlohmann::json sum = summary.is_object() ? summary : nlohmann::json::object();
  sum["writer"] = s.ToJson();
  sum["records"] = s.records_written;
  sum["dropped"] = s.ring_dropped + s.disk_lost_records;
  header_["summary"] = sum;
  bool header_ok = false;
  try {
    WriteHeader(header_);
    header_ok = true;
  } catch (const std::exception&) {
  }
  if (!header_ok) {
    // Too big: drop the bulky members (histograms) and say so.
    for (const char* key : {"histograms", "statistics"}) {
      sum.erase(key);
      sum["summary_truncated"] = true;
      header_["summary"] = sum;
      try {
        WriteHeader(header_);
        header_ok = true;
        break;
      } catch (const std::exception&) {
      }
    }
  }
  ::fdatasync(fd_);
  ::close(fd_);
  fd_ = -1;
  if (!header_ok) {
    throw std::runtime_error("log: could not rewrite the header of '" + path_ +
                             "' with the run summary (records are intact)");
  }
  return s;
}

nlohmann::json ReadLogHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("log: cannot open '" + path + "'");
  std::string first;
  std::getline(in, first);
  if (first.rfind(kMagic, 0) != 0) {
    throw std::runtime_error("log: '" + path + "' is not a hapticrig log (no '" + kMagic +
                             "' line)");
  }
  const auto pos = first.find("header_bytes=");
  if (pos == std::string::npos) throw std::runtime_error("log: '" + path + "': bad first line");
  // The size comes from the file: check it before allocating (tests/fuzz/log_header).
  const std::string size_text = first.substr(pos + 13, first.find(' ', pos + 13) - pos - 13);
  char* end = nullptr;
  const unsigned long long header_bytes = std::strtoull(size_text.c_str(), &end, 10);
  in.seekg(0, std::ios::end);
  const auto file_bytes = static_cast<unsigned long long>(in.tellg());
  if (size_text.empty() || *end != '\0' || header_bytes <= first.size()) {
    throw std::runtime_error("log: '" + path + "': bad header_bytes '" + size_text +
                             "' in the first line");
  }
  if (header_bytes > file_bytes) throw std::runtime_error("log: '" + path + "': header is cut short");
  in.seekg(static_cast<std::streamoff>(first.size() + 1));
  std::string body(header_bytes - first.size() - 1, '\0');
  in.read(body.data(), static_cast<std::streamsize>(body.size()));
  if (!in) throw std::runtime_error("log: '" + path + "': header is cut short");
  try {
    return nlohmann::json::parse(body);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error("log: '" + path + "': header is not valid JSON (" + e.what() + ")");
  }
}

}  // namespace hapticrig
