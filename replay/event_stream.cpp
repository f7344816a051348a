// The contact-event stream: writer and reader (API and promises in event_stream.hpp).
//
// File layout:
//   1. a zstd skippable frame (magic 0x184D2A5D) holding "DRAGSIM-EVENTS" + format version
//      (little-endian UInt32): a cheap, fixed 26-byte magic;
//   2. a normal zstd frame holding one capnp Header message (format version, fingerprint);
//   3. data frames: each one independent zstd frame (content checksum and content size on)
//      whose content is a sequence of capnp flat-array messages, one Event each.
// Frames are atomic: a reader keeps a frame's events only when the whole frame is valid.
//
// The reader must never crash, hang, allocate without bound or throw on damaged bytes: every
// length read from the file is checked against the bytes that are really there before use.
// The writer must never leave a half-written frame behind when it can help it, and never
// throws from its destructor.
#include "replay/event_stream.hpp"

#include <capnp/message.h>
#include <capnp/serialize.h>
#include <fcntl.h>
#include <unistd.h>
#include <zstd.h>
#include <zstd_errors.h>

#include <algorithm>
#include <functional>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <optional>

#include "replay/events.capnp.h"

namespace dragsim {

bool operator==(const ContactBegin& a, const ContactBegin& b) {
  return a.step == b.step && a.first == b.first && a.second == b.second;
}
bool operator==(const ContactEnd& a, const ContactEnd& b) {
  return a.step == b.step && a.first == b.first && a.second == b.second;
}
namespace {
// Bitwise, so that -0.0 != 0.0 and a NaN equals itself: the stream promises exact bits.
bool same_bits(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }
bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(),
                                            [](double x, double y) { return same_bits(x, y); });
}
}  // namespace
bool operator==(const TracerSampleEvent& a, const TracerSampleEvent& b) {
  return a.step == b.step && same_bits(a.time, b.time) && same_bits(a.x, b.x) && same_bits(a.y, b.y) &&
         same_bits(a.vx, b.vx) && same_bits(a.vy, b.vy) && same_bits(a.fx_contact, b.fx_contact) &&
         same_bits(a.fy_contact, b.fy_contact) && same_bits(a.omega, b.omega);
}
bool operator==(const DigestEvent& a, const DigestEvent& b) { return a.step == b.step && a.digest == b.digest; }
bool operator==(const ForceChainFrame& a, const ForceChainFrame& b) {
  return a.step == b.step && a.first == b.first && a.second == b.second &&
         same_bits(a.normal_force, b.normal_force) && same_bits(a.tangential_force, b.tangential_force);
}

namespace {

constexpr std::uint32_t kFormatVersion = 1;
constexpr std::uint32_t kSkippableMagic = 0x184D2A5Du;  // one of zstd's 16 skippable magics
constexpr char kMagicId[] = "DRAGSIM-EVENTS";
constexpr std::size_t kMagicIdLen = sizeof(kMagicId) - 1;
constexpr std::size_t kMagicPayload = kMagicIdLen + 4;          // id + version
constexpr std::size_t kMagicFrameBytes = 8 + kMagicPayload;     // magic + size + payload = 26
constexpr int kCompressionLevel = 3;
constexpr std::size_t kBlockSizeMax = 128 * 1024;               // ZSTD_BLOCKSIZE_MAX

void put_le32(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

// The exact 26 bytes every stream starts with.
std::string magic_frame() {
  std::string m;
  put_le32(m, kSkippableMagic);
  put_le32(m, static_cast<std::uint32_t>(kMagicPayload));
  m.append(kMagicId, kMagicIdLen);
  put_le32(m, kFormatVersion);
  return m;
}

std::string errno_text(int err) { return std::strerror(err); }
std::string bytes_text(std::size_t n) { return std::to_string(n) + (n == 1 ? " byte" : " bytes"); }

// ---- encoding ---------------------------------------------------------------------------

void append_message(std::string& out, capnp::MessageBuilder& message) {
  kj::Array<capnp::word> flat = capnp::messageToFlatArray(message);
  kj::ArrayPtr<const kj::byte> bytes = flat.asBytes();
  out.append(reinterpret_cast<const char*>(bytes.begin()), bytes.size());
}

void set_change(wire::ContactChange::Builder b, std::int64_t step, std::uint32_t first, std::uint32_t second) {
  b.setStep(step);
  b.setFirst(first);
  b.setSecond(second);
}

template <typename T, typename ListBuilder>
void fill_list(ListBuilder list, const std::vector<T>& values) {
  for (std::size_t i = 0; i < values.size(); ++i) list.set(static_cast<unsigned>(i), values[i]);
}

void encode_event(std::string& out, const Event& event) {
  capnp::MallocMessageBuilder message;
  auto e = message.initRoot<wire::Event>();
  if (auto* v = std::get_if<ContactBegin>(&event)) {
    set_change(e.initContactBegin(), v->step, v->first, v->second);
  } else if (auto* v = std::get_if<ContactEnd>(&event)) {
    set_change(e.initContactEnd(), v->step, v->first, v->second);
  } else if (auto* v = std::get_if<TracerSampleEvent>(&event)) {
    auto t = e.initTracerSample();
    t.setStep(v->step);
    t.setTime(v->time);
    t.setX(v->x);
    t.setY(v->y);
    t.setVx(v->vx);
    t.setVy(v->vy);
    t.setFxContact(v->fx_contact);
    t.setFyContact(v->fy_contact);
    t.setOmega(v->omega);
  } else if (auto* v = std::get_if<DigestEvent>(&event)) {
    auto d = e.initDigest();
    d.setStep(v->step);
    d.setDigest(v->digest);
  } else if (auto* v = std::get_if<ForceChainFrame>(&event)) {
    auto f = e.initForceChain();
    f.setStep(v->step);
    fill_list(f.initFirst(static_cast<unsigned>(v->first.size())), v->first);
    fill_list(f.initSecond(static_cast<unsigned>(v->second.size())), v->second);
    fill_list(f.initNormalForce(static_cast<unsigned>(v->normal_force.size())), v->normal_force);
    fill_list(f.initTangentialForce(static_cast<unsigned>(v->tangential_force.size())), v->tangential_force);
  }
  append_message(out, message);
}

std::string encode_header(const std::string& fingerprint, const std::string& provenance) {
  capnp::MallocMessageBuilder message;
  auto h = message.initRoot<wire::Header>();
  h.setFormatVersion(kFormatVersion);
  h.setFingerprint(fingerprint);
  h.setProvenance(provenance);
  std::string out;
  append_message(out, message);
  return out;
}

// One independent frame with content size and checksum, so a reader can verify it alone.
std::string compress_frame(ZSTD_CCtx* cctx, const std::string& content) {
  std::string out(ZSTD_compressBound(content.size()), '\0');
  std::size_t n = ZSTD_compress2(cctx, out.data(), out.size(), content.data(), content.size());
  if (ZSTD_isError(n)) throw EventStreamError(std::string("event stream: zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(n);
  return out;
}

// ---- decoding ---------------------------------------------------------------------------

template <typename T, typename ListReader>
std::vector<T> read_list(ListReader list) {
  std::vector<T> out;
  out.reserve(list.size());
  for (auto v : list) out.push_back(v);
  return out;
}

// Throws kj::Exception on malformed pointers; returns nullopt for a union member this build
// does not know (a newer writer), which the caller reports as corrupt.
std::optional<Event> decode_event(wire::Event::Reader e) {
  switch (e.which()) {
    case wire::Event::CONTACT_BEGIN: {
      auto c = e.getContactBegin();
      return ContactBegin{c.getStep(), c.getFirst(), c.getSecond()};
    }
    case wire::Event::CONTACT_END: {
      auto c = e.getContactEnd();
      return ContactEnd{c.getStep(), c.getFirst(), c.getSecond()};
    }
    case wire::Event::TRACER_SAMPLE: {
      auto t = e.getTracerSample();
      return TracerSampleEvent{t.getStep(), t.getTime(), t.getX(), t.getY(), t.getVx(),
                               t.getVy(), t.getFxContact(), t.getFyContact(), t.getOmega()};
    }
    case wire::Event::DIGEST: {
      auto d = e.getDigest();
      return DigestEvent{d.getStep(), d.getDigest()};
    }
    case wire::Event::FORCE_CHAIN: {
      auto f = e.getForceChain();
      ForceChainFrame out;
      out.step = f.getStep();
      out.first = read_list<std::uint32_t>(f.getFirst());
      out.second = read_list<std::uint32_t>(f.getSecond());
      out.normal_force = read_list<double>(f.getNormalForce());
      out.tangential_force = read_list<double>(f.getTangentialForce());
      return out;
    }
  }
  return std::nullopt;
}

// Splits decompressed content into flat-array messages and calls `each` on every root.
// Returns an empty string on success, else what is wrong. Never throws.
template <typename Each>
std::string for_each_message(kj::ArrayPtr<const capnp::word> words, Each&& each) {
  try {
    std::size_t index = 0;
    while (words.size() > 0) {
      std::size_t need = capnp::expectedSizeInWordsFromPrefix(words);
      if (need > words.size()) return "message " + std::to_string(index) + " runs past the end of the frame";
      kj::ArrayPtr<const capnp::word> one = words.slice(0, need);
      capnp::ReaderOptions options;
      // Each word is read once; the margin covers the segment table and list tags.
      options.traversalLimitInWords = 2 * need + 1024;
      capnp::FlatArrayMessageReader reader(one, options);
      if (reader.getEnd() != one.end()) return "message " + std::to_string(index) + " has a bad segment table";
      std::string problem = each(reader);
      if (!problem.empty()) return "message " + std::to_string(index) + ": " + problem;
      words = words.slice(need, words.size());
      ++index;
    }
    return {};
  } catch (const kj::Exception& e) {
    return std::string("malformed message: ") + e.getDescription().cStr();
  } catch (const std::exception& e) {
    return std::string("malformed message: ") + e.what();
  }
}

enum class FrameStatus { ok, truncated, corrupt };

struct FrameResult {
  FrameStatus status = FrameStatus::ok;
  std::size_t end = 0;                 // offset after the frame (when ok)
  std::vector<std::uint64_t> content;  // decompressed; 8-byte aligned, as capnp needs
  std::string problem;
};

// capnp::word is a wrapper of one uint64 (and not copyable, so no vector<word>).
kj::ArrayPtr<const capnp::word> as_words(const std::vector<std::uint64_t>& v) {
  return kj::arrayPtr(reinterpret_cast<const capnp::word*>(v.data()), v.size());
}

std::uint32_t read_le32(const unsigned char* p) {
  return std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8 | std::uint32_t(p[2]) << 16 | std::uint32_t(p[3]) << 24;
}

// Size of a zstd frame header from its descriptor byte (RFC 8878 3.1.1.1); zstd exports
// ZSTD_frameHeaderSize only to static linkers. Needs the 5 bytes of magic + descriptor.
std::size_t frame_header_size(const unsigned char* p) {
  const unsigned fhd = p[4];
  const bool single_segment = (fhd >> 5) & 1;
  static constexpr std::size_t kDictIdBytes[] = {0, 1, 2, 4};
  static constexpr std::size_t kContentSizeBytes[] = {0, 2, 4, 8};
  const std::size_t fcs = (fhd >> 6) == 0 ? (single_segment ? 1 : 0) : kContentSizeBytes[fhd >> 6];
  return 5 + (single_segment ? 0 : 1) + kDictIdBytes[fhd & 3] + fcs;
}

// Walks the block headers of the zstd frame at `p` (its header is `header_size` bytes) as far
// as `avail` bytes allow. Returns the number of blocks and the smallest frame extent that
// the headers seen so far imply. zstd has already checked the structure when it matters.
struct BlockWalk { std::size_t blocks = 0; std::size_t extent = 0; };
BlockWalk walk_blocks(const unsigned char* p, std::size_t avail, std::size_t header_size, bool checksum) {
  const std::size_t trailer = checksum ? 4 : 0;
  BlockWalk w;
  std::size_t pos = header_size;
  for (;;) {
    if (avail < pos + 3) {
      w.extent = pos + 3 + trailer;
      return w;
    }
    std::uint32_t bh = std::uint32_t(p[pos]) | std::uint32_t(p[pos + 1]) << 8 | std::uint32_t(p[pos + 2]) << 16;
    const bool last = bh & 1;
    const unsigned type = (bh >> 1) & 3;
    pos += 3 + (type == 1 ? 1 : (bh >> 3));  // an RLE block stores one byte
    ++w.blocks;
    if (last || pos > avail) {
      w.extent = pos + (last ? trailer : 3 + trailer);
      return w;
    }
  }
}

// Decodes the frame that starts at data[pos]. Never throws.
FrameResult decode_frame(ZSTD_DCtx* dctx, const std::vector<unsigned char>& data, std::size_t pos) {
  FrameResult r;
  const unsigned char* p = data.data() + pos;
  const std::size_t avail = data.size() - pos;
  auto fail = [&](FrameStatus s, std::string why) {
    r.status = s;
    r.problem = std::move(why);
    r.content.clear();
    return std::move(r);
  };
  const std::string at = " at byte " + std::to_string(pos);
  const std::size_t extent = ZSTD_findFrameCompressedSize(p, avail);
  if (ZSTD_isError(extent)) {
    if (ZSTD_getErrorCode(extent) != ZSTD_error_srcSize_wrong)
      return fail(FrameStatus::corrupt, "corrupt frame" + at + ": " + ZSTD_getErrorName(extent));
    const std::size_t header = avail >= 5 ? frame_header_size(p) : 0;
    if (avail < 5 || header > avail)
      return fail(FrameStatus::truncated, "truncated: the last frame starts" + at + " and its header is incomplete (" +
                                              std::to_string(avail) + " bytes present)");
    BlockWalk w = walk_blocks(p, avail, header, (p[4] >> 2) & 1);
    return fail(FrameStatus::truncated, "truncated: the last frame starts" + at + " and needs at least " +
                                            bytes_text(w.extent > avail ? w.extent - avail : 1) + " more");
  }
  if (extent > avail)  // zstd should not report this, but never trust a length blindly
    return fail(FrameStatus::truncated, "truncated: the last frame starts" + at + " and needs " +
                                            bytes_text(extent - avail) + " more");
  if (avail < 5 || read_le32(p) != ZSTD_MAGICNUMBER)
    return fail(FrameStatus::corrupt, "corrupt frame" + at + ": not a zstd data frame");
  // Frame header descriptor, bit 2: content checksum. Without it damage could go unnoticed.
  if (((p[4] >> 2) & 1) == 0) return fail(FrameStatus::corrupt, "corrupt frame" + at + ": no content checksum");
  const unsigned long long size = ZSTD_getFrameContentSize(p, extent);
  if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN)
    return fail(FrameStatus::corrupt, "corrupt frame" + at + ": no valid content size");
  if (size % 8 != 0)
    return fail(FrameStatus::corrupt, "corrupt frame" + at + ": content size " + std::to_string(size) +
                                          " is not a whole number of capnp words");
  // A damaged size field must not make us allocate without bound: each block holds at most
  // 128 KiB, so the blocks really present bound the content.
  const BlockWalk w = walk_blocks(p, extent, frame_header_size(p), true);
  if (size > w.blocks * kBlockSizeMax)
    return fail(FrameStatus::corrupt, "corrupt frame" + at + ": content size " + std::to_string(size) +
                                          " exceeds what its " + std::to_string(w.blocks) + " blocks can hold");
  try {
    r.content.resize(static_cast<std::size_t>(size / 8));
  } catch (const std::bad_alloc&) {
    return fail(FrameStatus::corrupt, "corrupt frame" + at + ": content size " + std::to_string(size) + " is too large");
  }
  const std::size_t got = ZSTD_decompressDCtx(dctx, r.content.data(), size, p, extent);
  if (ZSTD_isError(got)) return fail(FrameStatus::corrupt, "corrupt frame" + at + ": " + ZSTD_getErrorName(got));
  if (got != size) return fail(FrameStatus::corrupt, "corrupt frame" + at + ": content shorter than its size field");
  r.end = pos + extent;
  return r;
}

std::vector<unsigned char> read_whole_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw EventStreamError("cannot open event stream '" + path + "': " + errno_text(errno));
  std::vector<unsigned char> data;
  unsigned char chunk[1 << 16];
  std::size_t n;
  while ((n = std::fread(chunk, 1, sizeof chunk, f)) > 0) data.insert(data.end(), chunk, chunk + n);
  const bool failed = std::ferror(f);
  const int err = errno;
  std::fclose(f);
  if (failed) throw EventStreamError("cannot read event stream '" + path + "': " + errno_text(err));
  return data;
}

// ---- file output ------------------------------------------------------------------------

// Writes all of `bytes`, then fsyncs: a frame counts as written only once it is durable.
void write_all_and_sync(int fd, const std::string& path, const std::string& bytes, bool sync = true) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw EventStreamError("cannot write event stream '" + path + "': " + errno_text(n < 0 ? errno : EIO));
    done += static_cast<std::size_t>(n);
  }
  if (sync && ::fsync(fd) != 0) throw EventStreamError("cannot fsync event stream '" + path + "': " + errno_text(errno));
}

}  // namespace

// ---- EventWriter ------------------------------------------------------------------------

struct EventWriter::Impl {
  std::string path;
  int fd = -1;
  ZSTD_CCtx* cctx = nullptr;
  std::string pending;          // encoded messages not yet flushed
  std::size_t pending_events = 0;
  std::uint64_t offset = 0;

  ~Impl() {
    if (fd >= 0) ::close(fd);
    ZSTD_freeCCtx(cctx);
  }
};

EventWriter::EventWriter(const std::string& path, const std::string& fingerprint, std::uint64_t resume_offset,
                         const std::string& provenance)
    : impl_(new Impl) {
  try {
    Impl& s = *impl_;
    s.path = path;
    s.cctx = ZSTD_createCCtx();
    if (!s.cctx) throw EventStreamError("event stream: cannot create a zstd context");
    ZSTD_CCtx_setParameter(s.cctx, ZSTD_c_compressionLevel, kCompressionLevel);
    ZSTD_CCtx_setParameter(s.cctx, ZSTD_c_checksumFlag, 1);
    ZSTD_CCtx_setParameter(s.cctx, ZSTD_c_contentSizeFlag, 1);
    if (resume_offset == 0) {
      s.fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (s.fd < 0) throw EventStreamError("cannot create event stream '" + path + "': " + errno_text(errno));
      const std::string start = magic_frame() + compress_frame(s.cctx, encode_header(fingerprint, provenance));
      write_all_and_sync(s.fd, path, start);
      s.offset = start.size();
      return;
    }
    // Resume: the cut must land on a frame end at or after the header, or the appended frames
    // would follow half a frame. The existing header (and its fingerprint) is kept; checking
    // that the build matches is the checkpoint's job.
    // Only the frame boundaries matter here: events are checked and dropped, not kept.
    StreamContents existing = scan_event_stream(path, [](Event&&) {});
    const bool has_header = existing.frame_ends.size() >= 2;
    const bool boundary = std::find(existing.frame_ends.begin(), existing.frame_ends.end(), resume_offset) !=
                          existing.frame_ends.end();
    if (!has_header || !boundary || resume_offset < existing.frame_ends[1]) {
      std::string why = "cannot resume event stream '" + path + "' at byte " + std::to_string(resume_offset) + ": ";
      if (!has_header) why += "the stream has no valid header";
      else if (resume_offset > existing.valid_bytes)
        why += "beyond its valid prefix of " + std::to_string(existing.valid_bytes) + " bytes";
      else if (resume_offset < existing.frame_ends[1]) why += "inside the stream header";
      else why += "not a frame boundary";
      throw EventStreamError(why);
    }
    s.fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
    if (s.fd < 0) throw EventStreamError("cannot open event stream '" + path + "': " + errno_text(errno));
    if (::ftruncate(s.fd, static_cast<off_t>(resume_offset)) != 0)
      throw EventStreamError("cannot truncate event stream '" + path + "': " + errno_text(errno));
    if (::fsync(s.fd) != 0) throw EventStreamError("cannot fsync event stream '" + path + "': " + errno_text(errno));
    if (::lseek(s.fd, static_cast<off_t>(resume_offset), SEEK_SET) < 0)
      throw EventStreamError("cannot seek in event stream '" + path + "': " + errno_text(errno));
    s.offset = resume_offset;
  } catch (...) {
    delete impl_;
    throw;
  }
}

EventWriter::~EventWriter() {
  try {
    flush();
  } catch (const std::exception& e) {
    // A destructor cannot report by throwing; losing events silently would be worse.
    std::fprintf(stderr, "dragsim: event stream: %zu events lost: %s\n", impl_->pending_events, e.what());
  } catch (...) {
    std::fprintf(stderr, "dragsim: event stream: %zu events lost\n", impl_->pending_events);
  }
  delete impl_;
}

void EventWriter::add(const Event& event) {
  encode_event(impl_->pending, event);
  ++impl_->pending_events;
}

void EventWriter::flush(bool sync) {
  Impl& s = *impl_;
  if (s.pending_events == 0) {
    if (sync && ::fsync(s.fd) != 0)  // frames written without a sync since the last one
      throw EventStreamError("cannot fsync event stream '" + s.path + "': " + errno_text(errno));
    return;
  }
  const std::string frame = compress_frame(s.cctx, s.pending);
  try {
    write_all_and_sync(s.fd, s.path, frame, sync);
  } catch (...) {
    // Cut a partial frame back off (best effort), so a later flush still lands on a boundary
    // and the buffered events are kept for it.
    if (::ftruncate(s.fd, static_cast<off_t>(s.offset)) == 0) ::lseek(s.fd, static_cast<off_t>(s.offset), SEEK_SET);
    throw;
  }
  s.offset += frame.size();
  s.pending.clear();
  // A buffer that held a large frame (a stream's opening contacts: about 16 B per body)
  // gives that memory back instead of keeping it for the rest of the run.
  if (s.pending.capacity() > (std::size_t{1} << 20)) std::string().swap(s.pending);
  s.pending_events = 0;
}

std::uint64_t EventWriter::offset() const { return impl_->offset; }
std::size_t EventWriter::buffered() const { return impl_->pending_events; }
std::size_t EventWriter::buffered_bytes() const { return impl_->pending.size(); }

// ---- reader -----------------------------------------------------------------------------

StreamContents read_event_stream(const std::string& path) {
  std::vector<Event> events;
  StreamContents c = scan_event_stream(path, [&](Event&& e) { events.push_back(std::move(e)); });
  c.events = std::move(events);
  return c;
}

StreamContents scan_event_stream(const std::string& path, const std::function<void(Event&&)>& sink) {
  const std::vector<unsigned char> data = read_whole_file(path);
  StreamContents c;
  c.file_bytes = data.size();
  auto stop = [&](StreamTail tail, std::string problem) {
    c.tail = tail;
    c.problem = std::move(problem);
    return std::move(c);
  };

  // The magic frame is fixed bytes. A file that is a proper prefix of it is a stream cut off
  // before its first write finished; anything else is not ours.
  const std::string magic = magic_frame();
  const std::size_t head = std::min(data.size(), magic.size());
  const bool prefix_matches = std::equal(data.begin(), data.begin() + static_cast<std::ptrdiff_t>(head), magic.begin());
  if (!prefix_matches) {
    const bool ours = data.size() >= 8 + kMagicIdLen && read_le32(data.data()) == kSkippableMagic &&
                      std::memcmp(data.data() + 8, kMagicId, kMagicIdLen) == 0;
    if (ours && data.size() >= kMagicFrameBytes && read_le32(data.data() + 4) == kMagicPayload)
      throw EventStreamError("'" + path + "' is a dragsim event stream of format version " +
                             std::to_string(read_le32(data.data() + 8 + kMagicIdLen)) + "; this build reads version " +
                             std::to_string(kFormatVersion));
    throw EventStreamError("'" + path + "' is not a dragsim event stream");
  }
  if (data.size() < magic.size())
    return stop(StreamTail::truncated, "truncated: the file ends inside the stream magic (" +
                                           std::to_string(data.size()) + " of " + std::to_string(magic.size()) + " bytes)");
  c.frame_ends.push_back(magic.size());
  c.valid_bytes = magic.size();

  ZSTD_DCtx* dctx = ZSTD_createDCtx();
  if (!dctx) throw EventStreamError("event stream: cannot create a zstd context");
  struct FreeDctx { ZSTD_DCtx* d; ~FreeDctx() { ZSTD_freeDCtx(d); } } free_dctx{dctx};

  // Header frame: exactly one Header message.
  if (data.size() == magic.size()) return stop(StreamTail::truncated, "truncated: the stream header frame is missing");
  FrameResult header = decode_frame(dctx, data, magic.size());
  if (header.status != FrameStatus::ok)
    return stop(header.status == FrameStatus::truncated ? StreamTail::truncated : StreamTail::corrupt,
                header.problem + " (stream header)");
  std::size_t headers = 0;
  std::string fingerprint, provenance;
  std::string problem = for_each_message(
      as_words(header.content),
      [&](capnp::MessageReader& m) -> std::string {
        auto h = m.getRoot<wire::Header>();
        if (h.getFormatVersion() != kFormatVersion)
          return "format version " + std::to_string(h.getFormatVersion()) + " in the header";
        fingerprint = h.getFingerprint();
        if (h.hasProvenance()) provenance = h.getProvenance();  // streams before 2026-12-15 have none
        ++headers;
        return {};
      });
  if (problem.empty() && headers != 1) problem = "expected one header message, found " + std::to_string(headers);
  if (!problem.empty())
    return stop(StreamTail::corrupt, "corrupt stream header at byte " + std::to_string(magic.size()) + ": " + problem);
  c.fingerprint = std::move(fingerprint);
  c.provenance = std::move(provenance);
  c.frame_ends.push_back(header.end);
  c.valid_bytes = header.end;

  // Data frames, each all or nothing.
  std::size_t pos = header.end;
  while (pos < data.size()) {
    FrameResult frame = decode_frame(dctx, data, pos);
    if (frame.status != FrameStatus::ok)
      return stop(frame.status == FrameStatus::truncated ? StreamTail::truncated : StreamTail::corrupt, frame.problem);
    std::vector<Event> events;
    problem = for_each_message(
        as_words(frame.content),
        [&](capnp::MessageReader& m) -> std::string {
          std::optional<Event> e = decode_event(m.getRoot<wire::Event>());
          if (!e) return "unknown event kind";
          events.push_back(std::move(*e));
          return {};
        });
    if (!problem.empty())
      return stop(StreamTail::corrupt, "corrupt frame at byte " + std::to_string(pos) + ": " + problem);
    for (Event& e : events) sink(std::move(e));  // only whole, valid frames reach the sink
    c.frame_ends.push_back(frame.end);
    c.valid_bytes = frame.end;
    pos = frame.end;
  }
  return c;
}

bool is_event_stream_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  unsigned char buf[8 + kMagicIdLen];
  const std::size_t n = std::fread(buf, 1, sizeof buf, f);
  std::fclose(f);
  return n == sizeof buf && read_le32(buf) == kSkippableMagic && std::memcmp(buf + 8, kMagicId, kMagicIdLen) == 0;
}

const char* stream_tail_name(StreamTail tail) {
  return tail == StreamTail::clean ? "clean" : tail == StreamTail::truncated ? "truncated" : "corrupt";
}

}  // namespace dragsim
