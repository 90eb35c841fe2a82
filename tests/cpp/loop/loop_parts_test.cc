// The named parts of the loop body (loop_parts.h), each on its own: the host
// pacer skips the deadlines an overrun covered and flags the next tick; the
// sequence tracker counts lost reports in serial-number arithmetic and faults
// a repeated, backward or too large step; the stop rule tolerates a bounded
// streak of rejected reports, names the first way out that applies, and
// trips the watchdog; a log record carries the tick as read and written.
#include "hapticrig/loop/loop_parts.h"

#include <gtest/gtest.h>

#include <string>

namespace hapticrig {
namespace {

constexpr std::int64_t kT = 1'000'000;  // 1 ms [ns]

TEST(TickPacer, LockstepServesEveryDeadlineOnce) {
  TickPacer p(ClockSource::kLockstep, kT, 3);
  p.Begin(0);
  std::uint64_t overruns = 0, late = 0;
  std::uint32_t flags = 0;
  int ticks = 0;
  while (p.More()) {
    p.Advance(0, true, p.deadline(), &overruns, &late, &flags);
    ++ticks;
  }
  EXPECT_EQ(ticks, 3);
  EXPECT_EQ(p.deadline(), 3u);
  EXPECT_EQ(overruns + late + flags, 0u);
}

TEST(TickPacer, HostOverrunSkipsTheDeadlinesItCoveredAndFlagsTheNextTick) {
  // The tick of deadline 0 ends 3.5 T after it: deadlines 1, 2, 3 are gone.
  TickPacer p(ClockSource::kHost, kT, 10);
  p.Begin(0);
  std::uint64_t overruns = 0, late = 0;
  std::uint32_t flags = 0;
  p.Advance(3 * kT + kT / 2, true, 0, &overruns, &late, &flags);
  EXPECT_EQ(p.deadline(), 4u);
  EXPECT_EQ(overruns, 3u);
  EXPECT_EQ(late, 1u);
  EXPECT_EQ(flags, static_cast<std::uint32_t>(kFlagLate));
  // Never past the end: 6 deadlines left, an overrun of 100 T skips 5 of them.
  p.Advance(100 * kT, true, 4, &overruns, &late, &flags);
  EXPECT_EQ(p.deadline(), 10u);
  EXPECT_EQ(overruns, 8u);
  EXPECT_FALSE(p.More());
}

TEST(TickPacer, DeviceClockFollowsTheReportIndexAndAStopCountsItsTick) {
  TickPacer p(ClockSource::kDevice, kT, 100);
  p.Begin(0);
  std::uint64_t overruns = 0, late = 0;
  std::uint32_t flags = 0;
  p.Advance(0, true, 41, &overruns, &late, &flags);
  EXPECT_EQ(p.deadline(), 42u);
  p.Advance(0, false, 99, &overruns, &late, &flags);  // no report: the index stays
  EXPECT_EQ(p.deadline(), 42u);
  p.Finish(50);
  EXPECT_EQ(p.deadline(), 51u);
}

TEST(SequenceTracker, CountsLostReportsAcrossTheWrap) {
  SequenceTracker s(100);
  EXPECT_EQ(s.Observe(0xFFFFFFFEu).index, 0u);
  const SequenceTracker::Step a = s.Observe(0xFFFFFFFFu);
  EXPECT_EQ(a.skipped, 0u);
  EXPECT_EQ(a.index, 1u);
  const SequenceTracker::Step b = s.Observe(2u);  // 0 and 1 lost
  EXPECT_FALSE(b.fault);
  EXPECT_EQ(b.skipped, 2u);
  EXPECT_EQ(b.index, 4u);
  EXPECT_STREQ(s.message(), "");
}

TEST(SequenceTracker, RepeatedBackwardOrTooLargeStepsAreFaultsThatSaySo) {
  SequenceTracker repeat(100);
  repeat.Observe(7);
  EXPECT_TRUE(repeat.Observe(7).fault);
  EXPECT_STREQ(repeat.message(),
               "device report sequence repeated: 7 after 7 (at most 100 reports may be lost); "
               "force set to zero");
  SequenceTracker back(100);
  back.Observe(7);
  EXPECT_TRUE(back.Observe(5).fault);
  EXPECT_NE(std::string(back.message()).find("went back: 5 after 7"), std::string::npos);
  SequenceTracker jump(100);
  jump.Observe(7);
  EXPECT_FALSE(jump.Observe(107).fault);  // 99 lost: allowed
  EXPECT_TRUE(jump.Observe(208).fault);   // 100 lost: more than the watchdog allows
  EXPECT_NE(std::string(jump.message()).find("jumped: 208 after 107"), std::string::npos);
}

TEST(SequenceTracker, MaxStepIsTheReportsTheWatchdogAllowsAndAtLeastTwo) {
  EXPECT_EQ(SequenceTracker::MaxStepFor(0.1, 1000.0), 100u);
  EXPECT_EQ(SequenceTracker::MaxStepFor(0.001, 1000.0), 2u);
  EXPECT_EQ(SequenceTracker::MaxStepFor(1e9, 1e9), 1000000000u);
}

TickRecord Tick(IoStatus read, IoStatus write) {
  TickRecord t;
  t.read_status = read;
  t.write_status = write;
  return t;
}

TEST(StopRule, ToleratesABoundedStreakOfRejectedReports) {
  StopRule rule(2, 100 * kT, 0);
  const TickRecord bad = Tick(IoStatus::kProtocolError, IoStatus::kProtocolError);
  StopRule::Inputs in;
  in.status = IoStatus::kProtocolError;
  in.tick = &bad;
  StopReason why = StopReason::kCompleted;
  EXPECT_FALSE(rule.Check(in, &why));
  EXPECT_FALSE(rule.Check(in, &why));
  const TickRecord good = Tick(IoStatus::kOk, IoStatus::kOk);
  StopRule::Inputs ok = in;
  ok.status = IoStatus::kOk;
  ok.tick = &good;
  EXPECT_FALSE(rule.Check(ok, &why));  // a good report ends the streak
  EXPECT_FALSE(rule.Check(in, &why));
  EXPECT_FALSE(rule.Check(in, &why));
  in.tick_index = 9;
  EXPECT_TRUE(rule.Check(in, &why));  // the third in a row
  EXPECT_EQ(why, StopReason::kDeviceError);
  EXPECT_STREQ(rule.message(), "device protocol error on read at tick 9");
  EXPECT_EQ(rule.protocol_errors(), 5u);
}

TEST(StopRule, NamesTheFirstWayOutThatApplies) {
  const TickRecord gone = Tick(IoStatus::kDisconnected, IoStatus::kDisconnected);
  StopRule::Inputs in;
  in.status = IoStatus::kDisconnected;
  in.tick = &gone;
  in.safety_tripped = true;
  in.safety_message = "instability detector: tripped";
  StopReason why = StopReason::kCompleted;
  StopRule a(3, 100 * kT, 0);
  EXPECT_TRUE(a.Check(in, &why));
  EXPECT_EQ(why, StopReason::kInstability);  // the safety trip comes before the device error
  in.safety_tripped = false;
  StopRule b(3, 100 * kT, 0);
  EXPECT_TRUE(b.Check(in, &why));
  EXPECT_EQ(why, StopReason::kDisconnected);
  in.log_failed = true;
  StopRule c(3, 100 * kT, 0);
  EXPECT_TRUE(c.Check(in, &why));
  EXPECT_EQ(why, StopReason::kLogFailed);
  in.sequence_fault = "device report sequence repeated";
  StopRule d(3, 100 * kT, 0);
  EXPECT_TRUE(d.Check(in, &why));
  EXPECT_EQ(why, StopReason::kDeviceError);
  EXPECT_STREQ(d.message(), "device report sequence repeated");
}

TEST(StopRule, WatchdogTripsWhenNoFreshSampleCameForTooLong) {
  StopRule rule(3, 100 * kT, 0);
  const TickRecord none = Tick(IoStatus::kTimeout, IoStatus::kTimeout);
  StopRule::Inputs in;
  in.status = IoStatus::kTimeout;
  in.tick = &none;
  StopReason why = StopReason::kCompleted;
  in.now_ns = 100 * kT;
  EXPECT_FALSE(rule.Check(in, &why));
  rule.NoteFresh(50 * kT);
  in.now_ns = 151 * kT;
  EXPECT_TRUE(rule.Check(in, &why));
  EXPECT_EQ(why, StopReason::kWatchdog);
  EXPECT_STREQ(rule.message(), "watchdog: no fresh device sample for 101.0 ms (limit 100.0 ms)");
}

TEST(LogRecordPart, CarriesTheTickAsReadAndWrittenWithItsFlags) {
  TickRecord t = Tick(IoStatus::kOk, IoStatus::kInvalidCommand);
  t.sample.encoder_counts = -12;
  t.sample.position_m = -6.3e-4;
  t.sample.sequence = 77;
  t.sample.echoed_sequence = 76;
  t.force_law_N = 1.5;
  t.force_command_N = 1.0;
  t.filter_flags = kFlagSaturated;
  t.write_done_ns = 2'000'500;
  const std::uint32_t flags = TickFlags(t);
  EXPECT_EQ(flags, static_cast<std::uint32_t>(kFlagSaturated | kFlagWriteError));
  EXPECT_EQ(TickFlags(Tick(IoStatus::kTimeout, IoStatus::kTimeout)),
            static_cast<std::uint32_t>(kFlagReadTimeout));
  EXPECT_EQ(TickFlags(Tick(IoStatus::kFault, IoStatus::kFault)),
            static_cast<std::uint32_t>(kFlagReadError | kFlagWriteError));
  const LogRecord r = MakeLogRecord(t, 1'000, 5, flags, t.write_done_ns - 2'000'000);
  EXPECT_EQ(r.host_time_ns, 1'000);
  EXPECT_EQ(r.tick, 5u);
  EXPECT_EQ(r.encoder_counts, -12);
  EXPECT_EQ(r.x_hat_m, -6.3e-4);
  EXPECT_EQ(r.force_law_N, 1.5);
  EXPECT_EQ(r.force_command_N, 1.0);
  EXPECT_EQ(r.sequence, 77u);
  EXPECT_EQ(r.echoed_sequence, 76u);
  EXPECT_EQ(r.flags, flags);
  EXPECT_EQ(r.compute_ns, 500u);  // write done 500 ns after the tick started
  EXPECT_EQ(MakeLogRecord(t, 0, 0, 0, -3).compute_ns, 0u);
  EXPECT_EQ(MakeLogRecord(t, 0, 0, 0, 1LL << 40).compute_ns, 0xFFFFFFFFu);
}

}  // namespace
}  // namespace hapticrig
