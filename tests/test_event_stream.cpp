// Tests of the contact-event stream (replay/event_stream.hpp): exact round trips, and that a
// damaged stream (cut at any byte, or with a flipped byte) reads back as an exact prefix
// without crashing or throwing. Files go to a per-test temporary directory.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "replay/event_stream.hpp"

#include "tests/test_util.hpp"

using dragsim_test::slurp;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

class EventStream : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("dragsim-events-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

// Writes a new file each time: rewriting a truncated file makes ext4 flush it on close.
void spit(const std::string& p, const std::string& bytes) {
  fs::remove(p);
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

double from_bits(std::uint64_t bits) {
  double d;
  std::memcpy(&d, &bits, sizeof d);
  return d;
}

// Deterministic events of every kind for frame `f`, including awkward doubles.
std::vector<Event> frame_events(int f, int n = 12) {
  std::vector<Event> out;
  for (int i = 0; i < n; ++i) {
    const std::int64_t step = 1000 * f + i;
    const auto a = static_cast<std::uint32_t>(7 * i + f), b = static_cast<std::uint32_t>(3 * i + 1);
    switch (i % 5) {
      case 0: out.push_back(ContactBegin{step, a, i % 2 ? kBottomWallId : b}); break;
      case 1: out.push_back(ContactEnd{step, a, i % 3 ? kTopWallId : b}); break;
      case 2:
        out.push_back(TracerSampleEvent{step, 0.001 * step, -0.0, 1e-310, -1e-310, 1.0 / 3.0,
                                        std::numeric_limits<double>::infinity(),
                                        from_bits(0x7FF8000000000123ull), -f * 2.5});
        break;
      case 3: out.push_back(DigestEvent{step, 0xDEADBEEF00000000ull + static_cast<std::uint64_t>(step)}); break;
      default: {
        ForceChainFrame fc{step, {}, {}, {}, {}};
        for (int k = 0; k < 5 + i; ++k) {
          fc.first.push_back(static_cast<std::uint32_t>(k));
          fc.second.push_back(k == 0 ? kBottomWallId : static_cast<std::uint32_t>(k + 100));
          fc.normal_force.push_back(k == 1 ? -0.0 : 1.5 * k + f);
          fc.tangential_force.push_back(k == 2 ? 4e-320 : -0.25 * k);
        }
        out.push_back(fc);
      }
    }
  }
  return out;
}

// A small stream of `frames` frames; returns all events, and the offsets after each flush.
struct Written { std::vector<Event> events; std::vector<std::size_t> counts; std::vector<std::uint64_t> ends; };
Written write_stream(const std::string& p, int frames, int per_frame = 12) {
  Written w;
  EventWriter writer(p, "test-fingerprint");
  w.ends.push_back(writer.offset());  // header end
  for (int f = 0; f < frames; ++f) {
    for (const Event& e : frame_events(f, per_frame)) {
      writer.add(e);
      w.events.push_back(e);
    }
    writer.flush();
    w.counts.push_back(w.events.size());
    w.ends.push_back(writer.offset());
  }
  return w;
}

std::vector<Event> first_n(const std::vector<Event>& v, std::size_t n) { return {v.begin(), v.begin() + n}; }

}  // namespace

// Every event kind survives several frames bit for bit (-0.0, subnormals, NaN payload, inf).
TEST_F(EventStream, RoundTripEveryKindExactly) {
  const std::string p = path("s.events");
  Written w = write_stream(p, 3);
  {
    // An empty force chain and the destructor's flush.
    EventWriter resumed(p, "ignored", w.ends.back());
    resumed.add(ForceChainFrame{99, {}, {}, {}, {}});
    EXPECT_EQ(resumed.buffered(), 1u);
  }
  w.events.push_back(ForceChainFrame{99, {}, {}, {}, {}});
  StreamContents c = read_event_stream(p);
  EXPECT_EQ(c.tail, StreamTail::clean) << c.problem;
  EXPECT_EQ(c.fingerprint, "test-fingerprint");
  ASSERT_EQ(c.events.size(), w.events.size());
  EXPECT_TRUE(c.events == w.events);
  EXPECT_EQ(c.valid_bytes, c.file_bytes);
  EXPECT_EQ(c.frame_ends.size(), 2u + 3u + 1u);  // magic, header, 3 frames, the resumed one
  // Equality is bitwise: -0.0 and 0.0 differ, a NaN equals itself.
  TracerSampleEvent t{1, 0, 0, 0, 0, 0, 0, 0, std::nan("")};
  TracerSampleEvent u = t;
  EXPECT_TRUE(t == u);
  u.x = -0.0;
  EXPECT_FALSE(t == u);
}

// A cut at every byte offset reads as the complete frames before the cut, never throws.
TEST_F(EventStream, TruncationAtEveryByte) {
  const std::string p = path("s.events");
  Written w = write_stream(p, 5, 20);
  const std::string bytes = slurp(p);
  const StreamContents full = read_event_stream(p);
  ASSERT_EQ(full.tail, StreamTail::clean);
  ASSERT_GE(bytes.size(), 500u);
  const std::string cut_path = path("cut.events");
  for (std::size_t cut = 0; cut <= bytes.size(); ++cut) {
    spit(cut_path, bytes.substr(0, cut));
    StreamContents c;
    ASSERT_NO_THROW(c = read_event_stream(cut_path)) << "cut " << cut;
    std::uint64_t expect_valid = 0;
    for (std::uint64_t e : full.frame_ends)
      if (e <= cut) expect_valid = e;
    std::size_t expect_events = 0;
    for (std::size_t f = 0; f < w.counts.size(); ++f)
      if (w.ends[f + 1] <= cut) expect_events = w.counts[f];
    const bool at_boundary = expect_valid == cut && cut >= w.ends[0];  // header needed for clean
    EXPECT_EQ(c.tail, at_boundary ? StreamTail::clean : StreamTail::truncated) << "cut " << cut << ": " << c.problem;
    EXPECT_EQ(c.valid_bytes, expect_valid) << "cut " << cut;
    EXPECT_EQ(c.file_bytes, cut);
    ASSERT_EQ(c.events.size(), expect_events) << "cut " << cut;
    EXPECT_TRUE(c.events == first_n(w.events, expect_events)) << "cut " << cut;
    if (!at_boundary) {
      EXPECT_FALSE(c.problem.empty());
    }
  }
}

// A flipped byte anywhere after the magic gives an exact prefix: the frames before it.
TEST_F(EventStream, FlippedByteGivesExactPrefix) {
  const std::string p = path("s.events");
  Written w = write_stream(p, 4);
  const std::string bytes = slurp(p);
  const std::string bad_path = path("bad.events");
  int detected = 0, tried = 0;
  for (std::size_t pos = 26; pos < bytes.size(); ++pos) {
    for (unsigned char mask : {0x01, 0x80, 0xFF}) {
      std::string damaged = bytes;
      damaged[pos] = static_cast<char>(damaged[pos] ^ mask);
      spit(bad_path, damaged);
      StreamContents c;
      ASSERT_NO_THROW(c = read_event_stream(bad_path)) << "byte " << pos;
      ++tried;
      // The damaged frame and everything after it are dropped.
      std::size_t before = 0;  // events of the frames that end before `pos`
      for (std::size_t f = 0; f < w.counts.size(); ++f)
        if (w.ends[f + 1] <= pos) before = w.counts[f];
      if (c.tail == StreamTail::clean) {
        // Only acceptable if the flip did not change any event (a benign header bit).
        // zstd's entropy headers have bits that do not change the output; the checksum
        // then proves the content is the original. Frame, magic and checksum bytes never.
        EXPECT_TRUE(c.events == w.events) << "byte " << pos;
        continue;
      }
      ++detected;
      EXPECT_FALSE(c.problem.empty());
      ASSERT_EQ(c.events.size(), before) << "byte " << pos << " mask " << int(mask) << ": " << c.problem;
      EXPECT_TRUE(c.events == first_n(w.events, before)) << "byte " << pos;
      EXPECT_LE(c.valid_bytes, pos);
    }
  }
  std::printf("[ flips ] %d of %d flips detected, the rest left the content unchanged\n", detected, tried);
  EXPECT_GE(detected, tried * 95 / 100);
}

// Damage to the 26-byte magic makes the file not a stream: EventStreamError, not a crash.
TEST_F(EventStream, DamagedMagicIsNotAStream) {
  const std::string p = path("s.events");
  write_stream(p, 1);
  const std::string bytes = slurp(p);
  for (std::size_t pos = 0; pos < 26; ++pos) {
    std::string damaged = bytes;
    damaged[pos] = static_cast<char>(damaged[pos] ^ 0x10);
    spit(p, damaged);
    EXPECT_THROW(read_event_stream(p), EventStreamError) << "byte " << pos;
  }
}

// Resuming at a frame boundary drops later frames and appends; other offsets throw.
TEST_F(EventStream, ResumeAtFrameBoundary) {
  const std::string p = path("s.events");
  Written w = write_stream(p, 3);
  const std::uint64_t after2 = w.ends[2];
  const std::vector<Event> fresh = frame_events(7, 9);
  {
    EventWriter writer(p, "test-fingerprint", after2);
    EXPECT_EQ(writer.offset(), after2);
    for (const Event& e : fresh) writer.add(e);
    writer.flush();
    EXPECT_GT(writer.offset(), after2);
    EXPECT_EQ(writer.buffered(), 0u);
  }
  StreamContents c = read_event_stream(p);
  EXPECT_EQ(c.tail, StreamTail::clean) << c.problem;
  std::vector<Event> expect = first_n(w.events, w.counts[1]);
  expect.insert(expect.end(), fresh.begin(), fresh.end());
  EXPECT_TRUE(c.events == expect);
  // Resuming right after the header is allowed: an empty event sequence.
  { EventWriter writer(p, "test-fingerprint", w.ends[0]); }
  EXPECT_TRUE(read_event_stream(p).events.empty());
  // Not a boundary, inside the header, beyond the end: all refused, file untouched.
  write_stream(p, 3);
  const std::string before = slurp(p);
  const std::uint64_t past_end = before.size() + 8;
  for (std::uint64_t bad : {after2 - 1, after2 + 1, std::uint64_t{10}, std::uint64_t{26}, past_end}) {
    EXPECT_THROW(EventWriter(p, "x", bad), EventStreamError) << bad;
  }
  EXPECT_EQ(slurp(p), before);
  // A stream whose tail is damaged can still be resumed at a boundary of its valid prefix.
  spit(p, before.substr(0, before.size() - 3));
  { EventWriter writer(p, "test-fingerprint", w.ends[2]); }
  StreamContents r = read_event_stream(p);
  EXPECT_EQ(r.tail, StreamTail::clean);
  EXPECT_TRUE(r.events == first_n(w.events, w.counts[1]));
}

// Frames written without a sync (the run driver's, to bound its buffer between
// checkpoints) are frames like any other: the stream reads back whole, frame by frame,
// and the buffer is empty after each.
TEST_F(EventStream, UnsyncedFramesReadBackLikeSyncedOnes) {
  const std::string p = path("s.events");
  const std::vector<Event> a = frame_events(1, 40), b = frame_events(2, 40);
  {
    EventWriter writer(p, "test-fingerprint");
    for (const Event& e : a) writer.add(e);
    EXPECT_GT(writer.buffered_bytes(), 0u);
    const std::uint64_t before = writer.offset();
    writer.flush(false);
    EXPECT_GT(writer.offset(), before);
    EXPECT_EQ(writer.buffered(), 0u);
    EXPECT_EQ(writer.buffered_bytes(), 0u);
    for (const Event& e : b) writer.add(e);
    writer.flush();
    writer.flush();  // nothing buffered: only the sync
  }
  const StreamContents c = read_event_stream(p);
  EXPECT_EQ(c.tail, StreamTail::clean) << c.problem;
  std::vector<Event> expect = a;
  expect.insert(expect.end(), b.begin(), b.end());
  EXPECT_TRUE(c.events == expect);
  EXPECT_EQ(c.frame_ends.size(), 4u);  // the magic, the header and two frames of events
}

// A text file is not a stream: read throws, is_event_stream_file says no; a stream says yes.
TEST_F(EventStream, TextFileIsNotAStream) {
  const std::string text = path("notes.txt");
  spit(text, "step,first,second\n1,2,3\nThis is not an event stream at all.\n");
  EXPECT_THROW(read_event_stream(text), EventStreamError);
  try {
    read_event_stream(text);
  } catch (const EventStreamError& e) {
    EXPECT_NE(std::string(e.what()).find("not a dragsim event stream"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(is_event_stream_file(text));
  EXPECT_FALSE(is_event_stream_file(path("missing.events")));
  EXPECT_THROW(read_event_stream(path("missing.events")), EventStreamError);
  const std::string p = path("s.events");
  write_stream(p, 1);
  EXPECT_TRUE(is_event_stream_file(p));
}

// Creating a writer where the directory does not exist throws, naming the path.
TEST_F(EventStream, UnwritablePathThrowsNamingIt) {
  const std::string p = path("no/such/dir/s.events");
  try {
    EventWriter writer(p, "fp");
    FAIL() << "no exception";
  } catch (const EventStreamError& e) {
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
}

// A full disk is reported with the path and the system's reason, not ignored.
TEST_F(EventStream, DiskFullThrows) {
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  try {
    EventWriter writer("/dev/full", "fp");
    FAIL() << "no exception";
  } catch (const EventStreamError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/full"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(std::strerror(ENOSPC)), std::string::npos) << e.what();
  }
}

// Reports what the format costs, for the record (no assertion beyond sanity).
TEST_F(EventStream, SizeReport) {
  const std::string p = path("s.events");
  EventWriter writer(p, "fp");
  const std::uint64_t header_end = writer.offset();
  std::uint64_t before = writer.offset();
  std::uint64_t lcg = 12345;  // scattered grain ids among 20000, steps rising slowly
  auto next = [&lcg] { return static_cast<std::uint32_t>((lcg = lcg * 6364136223846793005ull + 1442695040888963407ull) >> 33); };
  for (int i = 0; i < 10000; ++i) {
    const std::uint32_t a = next() % 20000, b = next() % 20000;
    writer.add(i % 2 ? Event{ContactEnd{i / 8, a, b}} : Event{ContactBegin{i / 8, a, b}});
  }
  writer.flush();
  const double per_contact = double(writer.offset() - before) / 10000;
  before = writer.offset();
  writer.add(ContactBegin{1, 2, 3});
  writer.flush();
  const std::uint64_t one = writer.offset() - before;
  before = writer.offset();
  for (int i = 0; i < 1000; ++i)
    writer.add(TracerSampleEvent{i, i * 1e-4, 100 + std::sin(i * 0.01), 50 + std::cos(i * 0.01), std::sin(i * 0.3),
                                 std::cos(i * 0.7), std::sin(i * 1.1) * 1e3, std::cos(i * 1.3) * 1e3, std::sin(i * 0.05)});
  writer.flush();
  const double per_tracer = double(writer.offset() - before) / 1000;
  std::printf("[ size ] magic+header %llu B; contact events %.2f B each (10000 per frame), tracer samples "
              "%.2f B each (1000 per frame); a one-contact frame %llu B\n",
              static_cast<unsigned long long>(header_end), per_contact, per_tracer, static_cast<unsigned long long>(one));
  EXPECT_LT(per_contact, 48.0);
}
