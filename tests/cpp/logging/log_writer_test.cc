// The log file is self-describing and append-only with whole 96-byte records;
// a write failure (here a file-size limit, i.e. a full disk) is counted and
// never reaches the producer, and the file stays a whole number of records.
#include "hapticrig/logging/log_writer.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace hapticrig {
namespace {

std::string TempPath(const char* name) {
  return ::testing::TempDir() + "/" + name + "_" + std::to_string(::getpid()) + ".hrlog";
}

std::vector<LogRecord> ReadRecords(const std::string& path, std::size_t header_bytes) {
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(header_bytes));
  std::vector<LogRecord> out;
  LogRecord r;
  while (in.read(reinterpret_cast<char*>(&r), sizeof(r))) out.push_back(r);
  return out;
}

long FileSize(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 ? static_cast<long>(st.st_size) : -1;
}

TEST(LogRecord, ChecksumIsTheDocumentedWeightedWordSum) {
  LogRecord r;
  r.tick = 7;          // word 4 (bytes 16..19)
  r.sequence = 3;      // word 18 (bytes 72..75)
  SealRecord(&r);
  EXPECT_EQ(r.checksum, 0x9E3779B9u + 9u * 7u + 37u * 3u);
  EXPECT_TRUE(RecordIntact(r));
  r.x_hat_m = 1e-3;
  EXPECT_FALSE(RecordIntact(r));
}

TEST(LogWriter, WritesHeaderThenEveryRecordAndASummary) {
  const std::string path = TempPath("writer");
  LogWriterOptions opt;
  opt.header_bytes = 8192;
  LogWriter w(path, {{"device", {{"uri", "test://x"}}}, {"gains", {{"K_N_per_m", 500.0}}}}, opt);
  for (std::uint64_t i = 0; i < 5000; ++i) {
    LogRecord r;
    r.tick = i;
    r.host_time_ns = static_cast<std::int64_t>(i) * 1000000;
    r.x_hat_m = 1e-5 * static_cast<double>(i);
    ASSERT_TRUE(w.Push(r));
  }
  const LogWriterSummary s = w.Close({{"loop", {{"ticks", 5000}}}});
  EXPECT_EQ(s.records_written, 5000u);
  EXPECT_EQ(s.ring_dropped, 0u);
  EXPECT_EQ(FileSize(path), 8192 + 5000 * 96);

  std::ifstream in(path);
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "HAPTICRIG-LOG 1 header_bytes=8192 record_bytes=96");
  const nlohmann::json h = ReadLogHeader(path);
  EXPECT_EQ(h["schema"], "hapticrig.log/1");
  EXPECT_EQ(h["device"]["uri"], "test://x");
  EXPECT_EQ(h["fields"].size(), 15u);
  EXPECT_EQ(h["fields"][4]["name"], "x_hat_m");
  EXPECT_EQ(h["fields"][4]["unit"], "m");
  EXPECT_EQ(h["summary"]["records"], 5000);
  EXPECT_EQ(h["summary"]["dropped"], 0);
  EXPECT_EQ(h["summary"]["loop"]["ticks"], 5000);

  const auto recs = ReadRecords(path, 8192);
  ASSERT_EQ(recs.size(), 5000u);
  for (std::size_t i = 0; i < recs.size(); ++i) {
    ASSERT_TRUE(RecordIntact(recs[i])) << i;
    ASSERT_EQ(recs[i].tick, i);
  }
  std::remove(path.c_str());
}

TEST(LogWriter, RecordsReachTheFileWithinTheFlushIntervalWhileRunning) {
  // Crash safety rests on this: pwrite'd bytes survive kill -9.
  const std::string path = TempPath("flush");
  LogWriterOptions opt;
  opt.flush_interval_s = 0.01;
  LogWriter w(path, nlohmann::json::object(), opt);
  for (int i = 0; i < 100; ++i) w.Push(LogRecord{});
  std::this_thread::sleep_for(std::chrono::milliseconds(60));
  EXPECT_EQ(FileSize(path), 65536 + 100 * 96);
  w.Close({});
}

TEST(LogWriter, OverflowingRingIsCountedNotBlocking) {
  const std::string path = TempPath("overflow");
  LogWriterOptions opt;
  opt.ring_capacity_records = 64;
  opt.flush_interval_s = 0.05;
  LogWriter w(path, nlohmann::json::object(), opt);
  int accepted = 0;
  for (int i = 0; i < 1000; ++i) accepted += w.Push(LogRecord{}) ? 1 : 0;
  const LogWriterSummary s = w.Close({});
  EXPECT_EQ(s.ring_dropped + static_cast<std::uint64_t>(accepted), 1000u);
  EXPECT_GE(s.ring_dropped, 1000u - 2 * 64u);  // the writer drains at most once meanwhile
  EXPECT_EQ(s.records_written, static_cast<std::uint64_t>(accepted));
  EXPECT_EQ(ReadLogHeader(path)["summary"]["dropped"], s.ring_dropped);
  std::remove(path.c_str());
}

TEST(LogWriter, FullDiskIsCountedAndTheFileKeepsWholeRecords) {
  // RLIMIT_FSIZE makes pwrite fail with EFBIG past the limit, exactly like a
  // disk that fills up mid-run; SIGXFSZ is blocked by the writer thread.
  const std::string path = TempPath("diskfull");
  rlimit old;
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  const long limit = 65536 + 1000 * 96 + 50;  // room for 1000 records and a torn one
  rlimit lim = old;
  lim.rlim_cur = static_cast<rlim_t>(limit);
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  LogWriterSummary s;
  {
    LogWriter w(path, nlohmann::json::object());
    for (std::uint64_t i = 0; i < 3000; ++i) {
      LogRecord r;
      r.tick = i;
      EXPECT_TRUE(w.Push(r));
    }
    s = w.Close({});
  }
  setrlimit(RLIMIT_FSIZE, &old);
  EXPECT_EQ(s.records_written, 1000u);
  EXPECT_EQ(s.disk_lost_records, 2000u);
  EXPECT_GE(s.disk_errors, 1u);
  EXPECT_EQ(s.last_disk_error, "File too large");
  EXPECT_EQ(FileSize(path), 65536 + 1000 * 96);
  const nlohmann::json h = ReadLogHeader(path);
  EXPECT_EQ(h["summary"]["writer"]["disk_lost_records"], 2000);
  EXPECT_EQ(h["summary"]["dropped"], 2000);
  const auto recs = ReadRecords(path, 65536);
  ASSERT_EQ(recs.size(), 1000u);
  EXPECT_TRUE(RecordIntact(recs.back()));
  EXPECT_EQ(recs.back().tick, 999u);
  std::remove(path.c_str());
}

TEST(LogWriter, BadOptionsAndPathsSayWhatToChange) {
  LogWriterOptions opt;
  opt.flush_interval_s = 0.2;
  try {
    LogWriter w(TempPath("bad"), nlohmann::json::object(), opt);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(),
                 "flush_interval_s must be in (0, 0.05] s so a crash loses at most ~50 ms, got "
                 "0.2 s");
  }
  try {
    LogWriter w("/nonexistent-dir/x.hrlog", nlohmann::json::object());
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(),
                 "log: cannot create '/nonexistent-dir/x.hrlog': No such file or directory");
  }
}

}  // namespace
}  // namespace hapticrig
