// The contact-event stream: a sequence of independent zstd frames (checksum flag on), each
// holding whole Cap'n Proto messages (schema: replay/events.capnp). A reader returns the
// longest valid prefix and says whether the tail is truncated or corrupt. The promise is
// that contents are equal, not file bytes.
#pragma once
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace dragsim {

struct EventStreamError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Body ids of the walls in contact events (grains and the tracer use their own ids).
constexpr std::uint32_t kBottomWallId = 0xFFFFFFFEu;
constexpr std::uint32_t kTopWallId = 0xFFFFFFFFu;

struct ContactBegin { std::int64_t step; std::uint32_t first, second; };
struct ContactEnd { std::int64_t step; std::uint32_t first, second; };
struct TracerSampleEvent {
  std::int64_t step;
  double time, x, y, vx, vy, fx_contact, fy_contact, omega;
};
struct DigestEvent { std::int64_t step; std::uint64_t digest; };
struct ForceChainFrame {
  std::int64_t step;
  std::vector<std::uint32_t> first, second;   // touching pairs, canonical order
  std::vector<double> normal_force, tangential_force;  // signed magnitudes along n and t
};
using Event = std::variant<ContactBegin, ContactEnd, TracerSampleEvent, DigestEvent, ForceChainFrame>;

bool operator==(const ContactBegin&, const ContactBegin&);
bool operator==(const ContactEnd&, const ContactEnd&);
bool operator==(const TracerSampleEvent&, const TracerSampleEvent&);  // bitwise on doubles
bool operator==(const DigestEvent&, const DigestEvent&);
bool operator==(const ForceChainFrame&, const ForceChainFrame&);      // bitwise on doubles

// Appends frames to a stream file. Events are buffered and written as one zstd frame by
// flush() (and by the destructor). The stream starts with a small header frame that names
// the format version and the writer's build fingerprint.
class EventWriter {
 public:
  // Creates `path` (truncating), or with `resume_offset` > 0 opens an existing stream,
  // cuts it back to that byte offset (which must be a frame boundary) and appends.
  // `provenance` (JSON text) goes into the header of a new stream; a resumed one keeps its own.
  EventWriter(const std::string& path, const std::string& fingerprint, std::uint64_t resume_offset = 0,
              const std::string& provenance = "");
  ~EventWriter();
  EventWriter(const EventWriter&) = delete;
  EventWriter& operator=(const EventWriter&) = delete;

  void add(const Event& event);
  // Writes the buffered events as one frame, then (with `sync`) fsyncs the file. A
  // checkpoint needs the sync; a frame written only to bound the buffer does not (a frame
  // cut off by a crash is a truncated tail, and a resume cuts back to its checkpoint's
  // offset anyway).
  void flush(bool sync = true);
  std::uint64_t offset() const;       // bytes in the file after the last flush (a frame boundary)
  std::size_t buffered() const;       // events not yet flushed
  std::size_t buffered_bytes() const;  // their encoded size

 private:
  struct Impl;
  Impl* impl_;
};

enum class StreamTail { clean, truncated, corrupt };
const char* stream_tail_name(StreamTail tail);  // "clean", "truncated", "corrupt"

struct StreamContents {
  std::string fingerprint;          // from the header frame
  std::string provenance;           // from the header frame: JSON, or empty
  std::vector<Event> events;        // the longest valid prefix
  std::vector<std::uint64_t> frame_ends;  // byte offset after each valid frame
  std::uint64_t valid_bytes = 0;    // length of the valid prefix
  std::uint64_t file_bytes = 0;
  StreamTail tail = StreamTail::clean;
  std::string problem;              // what is wrong with the tail, when not clean
};

// Never throws on damaged content (that is reported in `tail`); throws EventStreamError
// only when the file cannot be opened or is not an event stream at all.
StreamContents read_event_stream(const std::string& path);

// The same, handing each event of the valid prefix to `sink` instead of keeping it (the
// returned `events` stays empty): decoded events are never all held at once (the file's
// compressed bytes still are).
StreamContents scan_event_stream(const std::string& path, const std::function<void(Event&&)>& sink);

// True when the file starts with the stream's magic (a zstd skippable frame of ours).
bool is_event_stream_file(const std::string& path);

}  // namespace dragsim
