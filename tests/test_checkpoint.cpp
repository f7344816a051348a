// Checkpoint files (checkpoint/checkpoint.hpp): a saved state comes back bit for bit and
// resumes to the same digest; one state gives one file; any damage (flipped byte,
// truncation, foreign file) is a CheckpointError and never a crash; writes are atomic; and
// HDF5's own tools (h5py, h5dump) read the files through our zstd plugin.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <hdf5.h>
#include <zstd.h>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/zstd_filter.h"
#include "engine/simulation.hpp"

using namespace dragsim;

namespace {

namespace fs = std::filesystem;

// A scene with contacts from the first step: grains on a jittered nx x ny grid of unit
// spacing, diameters 1.0 and 1.1 (so neighbours overlap and push apart), walls at y = 0 and
// box_y, and a D = 3 tracer at the centre pulled along -x.
struct Scene {
  Model model;
  Bodies bodies;
  bool has_tracer = true;
};

Scene grid_scene(int nx, int ny) {
  Scene s;
  s.model.box_x = nx;
  s.model.box_y = ny;
  s.bodies.add(0.5 * nx, 0.5 * ny, 3.0, 9.0);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> jitter(-0.05, 0.05);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const double x = i + 0.5 + jitter(rng), y = j + 0.5 + jitter(rng);
      if (std::hypot(x - 0.5 * nx, y - 0.5 * ny) < 2.2) continue;  // room for the tracer
      const double d = (i + j) % 2 ? 1.1 : 1.0;
      s.bodies.add(x, y, d, d * d);
    }
  return s;
}

struct SavedRun {
  Scene scene;
  EngineState state;
  std::uint64_t digest = 0;
};

SavedRun run_scene(int nx, int ny, long steps) {
  SavedRun r{grid_scene(nx, ny), {}, 0};
  Simulation sim(r.scene.model, r.scene.bodies, r.scene.has_tracer);
  sim.run(steps);
  r.state = sim.snapshot();
  r.digest = sim.state_digest();
  return r;
}

// The 20 x 20 box after 300 steps, shared by most tests (about 390 bodies).
const SavedRun& small_run() {
  static const SavedRun r = run_scene(20, 20, 300);
  return r;
}

CheckpointMeta meta_for(const SavedRun& r) {
  CheckpointMeta m;
  m.step = r.state.step;
  m.state_digest = r.digest;
  m.has_tracer = r.scene.has_tracer;
  m.scenario_toml = "[box]\nlx = 20.0\nly = 20.0\n# grains: \xc3\xa9 \xe2\x88\x85\n";
  m.fingerprint = build_fingerprint();
  m.provenance = R"({"run_id": "test", "branched_from": null})";
  m.events_offset = 123456789012ULL;
  return m;
}

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

void write_bytes(const fs::path& p, const std::vector<char>& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

template <class T, class A> bool bitwise_equal(const std::vector<T, A>& a, const std::vector<T, A>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}
bool bitwise_equal(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Every field of EngineState, compared by bits (so -0.0 != 0.0).
void expect_same_state(const EngineState& a, const EngineState& b) {
  EXPECT_EQ(a.step, b.step);
  const Bodies &p = a.bodies, &q = b.bodies;
  for (auto [name, u, v] : {std::tuple{"x", &p.x, &q.x}, {"y", &p.y, &q.y}, {"vx", &p.vx, &q.vx}, {"vy", &p.vy, &q.vy},
                            {"omega", &p.omega, &q.omega}, {"fx", &p.fx, &q.fx}, {"fy", &p.fy, &q.fy},
                            {"torque", &p.torque, &q.torque}, {"radius", &p.radius, &q.radius},
                            {"mass", &p.mass, &q.mass}, {"inv_mass", &p.inv_mass, &q.inv_mass},
                            {"inertia", &p.inertia, &q.inertia},
                            {"wall_spring_bottom", &a.wall_spring_bottom, &b.wall_spring_bottom},
                            {"wall_spring_top", &a.wall_spring_top, &b.wall_spring_top}})
    EXPECT_TRUE(bitwise_equal(*u, *v)) << name;
  EXPECT_TRUE(bitwise_equal(p.image_x, q.image_x));
  EXPECT_TRUE(bitwise_equal(p.image_y, q.image_y));
  ASSERT_EQ(a.springs.size(), b.springs.size());
  for (std::size_t k = 0; k < a.springs.size(); ++k) {
    EXPECT_EQ(a.springs[k].first, b.springs[k].first);
    EXPECT_EQ(a.springs[k].second, b.springs[k].second);
    EXPECT_TRUE(bitwise_equal(a.springs[k].xi, b.springs[k].xi));
  }
  ASSERT_EQ(a.external.size(), b.external.size());
  for (std::size_t k = 0; k < a.external.size(); ++k) {
    EXPECT_EQ(a.external[k].body, b.external[k].body);
    EXPECT_TRUE(bitwise_equal(a.external[k].fx, b.external[k].fx) && bitwise_equal(a.external[k].fy, b.external[k].fy));
  }
  EXPECT_TRUE(bitwise_equal(a.tracer_contact_x, b.tracer_contact_x));
  EXPECT_TRUE(bitwise_equal(a.tracer_contact_y, b.tracer_contact_y));
}

void expect_same_meta(const CheckpointMeta& a, const CheckpointMeta& b) {
  EXPECT_EQ(a.step, b.step);
  EXPECT_EQ(a.state_digest, b.state_digest);
  EXPECT_EQ(a.has_tracer, b.has_tracer);
  EXPECT_EQ(a.scenario_toml, b.scenario_toml);
  EXPECT_EQ(a.fingerprint, b.fingerprint);
  EXPECT_EQ(a.provenance, b.provenance);
  EXPECT_EQ(a.events_offset, b.events_offset);
}

// Reference XXH64 (seed 0), one-shot, written from the xxHash spec independently of the
// library's streaming copy: the tests use it to check the documented header and to reseal
// files whose HDF5 part they damage on purpose.
std::uint64_t xxh64(const unsigned char* p, std::size_t n) {
  const std::uint64_t P1 = 11400714785074694791ULL, P2 = 14029467366897019727ULL, P3 = 1609587929392839161ULL,
                      P4 = 9650029242287828579ULL, P5 = 2870177450012600261ULL;
  auto rotl = [](std::uint64_t x, int r) { return (x << r) | (x >> (64 - r)); };
  auto rd64 = [](const unsigned char* q) {
    std::uint64_t v;
    std::memcpy(&v, q, 8);  // the test machines are little-endian
    return v;
  };
  auto round = [&](std::uint64_t acc, std::uint64_t in) { return rotl(acc + in * P2, 31) * P1; };
  const unsigned char* end = p + n;
  std::uint64_t h;
  if (n >= 32) {
    std::uint64_t v[4] = {P1 + P2, P2, 0, 0 - P1};
    for (; end - p >= 32; p += 32)
      for (int k = 0; k < 4; ++k) v[k] = round(v[k], rd64(p + 8 * k));
    h = rotl(v[0], 1) + rotl(v[1], 7) + rotl(v[2], 12) + rotl(v[3], 18);
    for (auto x : v) h = (h ^ round(0, x)) * P1 + P4;
  } else {
    h = P5;
  }
  h += n;
  for (; end - p >= 8; p += 8) h = rotl(h ^ round(0, rd64(p)), 27) * P1 + P4;
  if (end - p >= 4) {
    std::uint32_t w;
    std::memcpy(&w, p, 4);
    h = rotl(h ^ (w * P1), 23) * P2 + P3;
    p += 4;
  }
  for (; p < end; ++p) h = rotl(h ^ (*p * P5), 11) * P1;
  h ^= h >> 33;
  h *= P2;
  h ^= h >> 29;
  h *= P3;
  return h ^ (h >> 32);
}

// Rewrites length and both checksums of the header after the HDF5 part was changed.
void reseal(std::vector<char>& bytes) {
  auto* u = reinterpret_cast<unsigned char*>(bytes.data());
  const std::uint64_t length = bytes.size(), sum = xxh64(u + 512, bytes.size() - 512);
  std::memcpy(u + 24, &length, 8);
  std::memcpy(u + 32, &sum, 8);
  std::memset(u + 40, 0, 8);
  const std::uint64_t head = xxh64(u, 512);
  std::memcpy(u + 40, &head, 8);
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Runs a shell command; returns its exit code and fills `out` with stdout and stderr.
int shell(const std::string& cmd, std::string& out) {
  out.clear();
  FILE* pipe = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, pipe)) > 0;) out.append(buf, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("dragsim-ckpt-" + std::to_string(::getpid()) + "-" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  // Writes the small run's checkpoint and returns its path.
  std::string write_small(const std::string& name = "c.h5") {
    const std::string path = file(name);
    write_checkpoint(path, small_run().state, meta_for(small_run()));
    return path;
  }

  // Expects read_checkpoint to throw CheckpointError and returns its message.
  static std::string read_error(const std::string& path) {
    try {
      read_checkpoint(path);
    } catch (const CheckpointError& e) {
      return e.what();
    }
    ADD_FAILURE() << "read_checkpoint(" << path << ") did not throw";
    return "";
  }

  fs::path dir_;
};

// The test scene is what it claims: contacts with non-zero tangential springs, wall
// springs, and the tracer's external force.
TEST_F(CheckpointTest, SceneHasSpringsAndExternalForce) {
  const EngineState& s = small_run().state;
  EXPECT_GT(s.bodies.size(), 350u);
  EXPECT_GT(s.springs.size(), 10u);
  EXPECT_EQ(s.external.size(), 1u);
  long wall = 0;
  for (double v : s.wall_spring_bottom) wall += v != 0.0;
  EXPECT_GT(wall, 0);
}

// Write then read gives every field back bit for bit, including -0.0 and a subnormal, and
// the restored engine has the saved run's digest and takes the same next 50 steps.
TEST_F(CheckpointTest, RoundTripIsBitwiseAndResumesTheRun) {
  SavedRun r = small_run();
  r.state.bodies.vx[1] = -0.0;
  r.state.bodies.torque[2] = 4.9e-324;
  const std::string path = file("rt.h5");
  const std::uint64_t size = write_checkpoint(path, r.state, meta_for(r));
  EXPECT_EQ(size, fs::file_size(path));
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  const Checkpoint c = read_checkpoint(path);
  expect_same_state(r.state, c.state);
  expect_same_meta(meta_for(r), c.meta);
  expect_same_meta(meta_for(r), read_checkpoint_meta(path));

  // Resume from the unmodified state: same digest now, and after 50 more steps.
  write_checkpoint(path, small_run().state, meta_for(small_run()));
  const Checkpoint saved = read_checkpoint(path);
  Simulation resumed = Simulation::restore(small_run().scene.model, saved.state, saved.meta.has_tracer);
  EXPECT_EQ(resumed.state_digest(), small_run().digest);
  Simulation original = Simulation::restore(small_run().scene.model, small_run().state, true);
  original.run(50);
  resumed.run(50);
  EXPECT_EQ(resumed.state_digest(), original.state_digest());
}

// Empty vectors survive: no springs, no external forces, empty strings, and even a state
// with no bodies at all.
TEST_F(CheckpointTest, EmptyVectorsRoundTrip) {
  Scene scene = grid_scene(6, 6);
  Bodies b;
  b.add(1.0, 1.0, 1.0, 1.0);  // one resting grain away from the walls: nothing to store
  b.y[0] = 3.0;
  Simulation sim(scene.model, b, false);
  sim.run(3);
  const EngineState lonely = sim.snapshot();
  ASSERT_TRUE(lonely.springs.empty());
  ASSERT_TRUE(lonely.external.empty());
  CheckpointMeta meta;  // all defaults: empty strings
  write_checkpoint(file("lonely.h5"), lonely, meta);
  const Checkpoint c = read_checkpoint(file("lonely.h5"));
  expect_same_state(lonely, c.state);
  expect_same_meta(meta, c.meta);
  EXPECT_EQ(Simulation::restore(scene.model, c.state, false).state_digest(), sim.state_digest());

  const EngineState nothing;
  write_checkpoint(file("nothing.h5"), nothing, meta);
  expect_same_state(nothing, read_checkpoint(file("nothing.h5")).state);
}

// The same state gives byte-identical files, also when written in a later second (no
// object timestamps anywhere in the file).
TEST_F(CheckpointTest, SameStateGivesIdenticalBytes) {
  const std::string a = write_small("a.h5");
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  const std::string b = write_small("b.h5");
  EXPECT_EQ(read_bytes(a), read_bytes(b));
}

// The user block follows the documented layout: magic, version 1, size 512, the file
// length, and XXH64 checksums of the HDF5 part and of the header.
TEST_F(CheckpointTest, HeaderFollowsTheDocumentedLayout) {
  ASSERT_EQ(xxh64(nullptr, 0), 0xEF46DB3751D8E999ULL);  // the spec's empty-input value
  const std::vector<char> bytes = read_bytes(write_small());
  ASSERT_GT(bytes.size(), 1024u);
  const auto* u = reinterpret_cast<const unsigned char*>(bytes.data());
  EXPECT_EQ(std::memcmp(u, "DRAGSIM-CKPT\0\0\0\0", 16), 0);
  auto field = [u](int at, int size) {
    std::uint64_t v = 0;
    std::memcpy(&v, u + at, size);  // little-endian machine, little-endian file
    return v;
  };
  EXPECT_EQ(field(16, 4), 1u);    // format version
  EXPECT_EQ(field(20, 4), 512u);  // user block size
  EXPECT_EQ(field(24, 8), bytes.size());
  EXPECT_EQ(field(32, 8), xxh64(u + 512, bytes.size() - 512));
  std::vector<unsigned char> header(u, u + 512);
  std::memset(header.data() + 40, 0, 8);
  EXPECT_EQ(field(40, 8), xxh64(header.data(), 512));
  EXPECT_EQ(std::memcmp(u + 512, "\x89HDF\r\n\x1a\n", 8), 0);  // the HDF5 superblock follows
}

// One flipped bit anywhere, in the header or the HDF5 part, is a CheckpointError.
TEST_F(CheckpointTest, FlippedByteIsDetected) {
  const std::string path = write_small();
  const std::vector<char> good = read_bytes(path);
  const std::size_t n = good.size();
  const std::vector<std::size_t> where = {0, 12, 14, 16, 20, 24, 32, 40, 100, 511, 512, 600, n / 2, n - 1};
  for (std::size_t at : where) {
    std::vector<char> bad = good;
    bad[at] ^= 0x10;
    write_bytes(path, bad);
    const std::string msg = read_error(path);
    EXPECT_FALSE(msg.empty()) << "flip at " << at;
    EXPECT_THROW(read_checkpoint_meta(path), CheckpointError) << "flip at " << at;
  }
  write_bytes(path, good);
  EXPECT_NO_THROW(read_checkpoint(path));
  // The data checksum names the damage plainly.
  std::vector<char> bad = good;
  bad[n / 2] ^= 1;
  write_bytes(path, bad);
  EXPECT_NE(read_error(path).find("checksum mismatch"), std::string::npos);
}

// A file cut short at any length is reported as truncated (or, with no magic left, as not
// a checkpoint), and the message gives the sizes where it can.
TEST_F(CheckpointTest, TruncationIsDetected) {
  const std::string path = write_small();
  const std::vector<char> good = read_bytes(path);
  for (std::size_t len : std::vector<std::size_t>{0, 100, 511, 512, good.size() / 2, good.size() - 1}) {
    write_bytes(path, std::vector<char>(good.begin(), good.begin() + static_cast<long>(len)));
    const std::string msg = read_error(path);
    EXPECT_TRUE(msg.find("truncated") != std::string::npos || msg.find("not a dragsim checkpoint") != std::string::npos)
        << "length " << len << ": " << msg;
    if (len >= 512) {
      EXPECT_NE(msg.find(std::to_string(len) + " of " + std::to_string(good.size()) + " bytes"), std::string::npos)
          << msg;
    }
  }
}

// A text file is not a checkpoint; neither is a missing file. Both throw with clear text.
TEST_F(CheckpointTest, ForeignFileIsNotACheckpoint) {
  const std::string text = file("notes.txt");
  std::ofstream(text) << "[box]\nlx = 20\n" << std::string(1000, '#') << "\n";
  EXPECT_FALSE(is_checkpoint_file(text));
  EXPECT_NE(read_error(text).find("not a dragsim checkpoint"), std::string::npos);
  EXPECT_FALSE(is_checkpoint_file(file("missing.h5")));
  EXPECT_NE(read_error(file("missing.h5")).find("No such file"), std::string::npos);
  EXPECT_TRUE(is_checkpoint_file(write_small()));
}

// Writing into a missing folder names the path and the cause, and leaves nothing behind.
TEST_F(CheckpointTest, MissingDirectoryFailsCleanly) {
  const std::string path = file("no/such/dir/c.h5");
  try {
    write_checkpoint(path, small_run().state, meta_for(small_run()));
    ADD_FAILURE() << "no error";
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No such file or directory"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

// A state whose arrays disagree is refused before anything is written.
TEST_F(CheckpointTest, InconsistentStateIsRefused) {
  EngineState s = small_run().state;
  s.bodies.vy.pop_back();
  try {
    write_checkpoint(file("c.h5"), s, meta_for(small_run()));
    ADD_FAILURE() << "no error";
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("bodies.vy"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_empty(dir_));
}

// A new checkpoint replaces the old one whole; a write that fails half-way (the file-size
// limit makes every write past 4 KiB fail, as a full disk would) reports the cause, removes
// its temporary file and leaves the previous checkpoint intact and readable.
TEST_F(CheckpointTest, OverwriteIsAtomic) {
  const std::string path = write_small();
  EngineState later = small_run().state;
  later.step += 1;
  later.bodies.x[0] += 0.25;
  CheckpointMeta meta = meta_for(small_run());
  write_checkpoint(path, later, meta);
  expect_same_state(later, read_checkpoint(path).state);
  const std::vector<char> before = read_bytes(path);

  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit small = old;
  small.rlim_cur = 4096;
  auto* previous = ::signal(SIGXFSZ, SIG_IGN);  // get EFBIG instead of being killed
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  std::string message;
  try {
    write_checkpoint(path, small_run().state, meta);
  } catch (const CheckpointError& e) {
    message = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old);
  ::signal(SIGXFSZ, previous);

  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find("File too large"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_EQ(read_bytes(path), before);
  expect_same_state(later, read_checkpoint(path).state);
  // And the library still works afterwards.
  write_checkpoint(path, small_run().state, meta);
  expect_same_state(small_run().state, read_checkpoint(path).state);
}

bool have_h5py() {
  std::string out;
  return fs::exists("/usr/bin/python3") && shell("/usr/bin/python3 -c 'import h5py'", out) == 0;
}

std::string plugin_env() { return "HDF5_PLUGIN_PATH=" + quote(DRAGSIM_HDF5_PLUGIN_DIR) + " "; }

std::string hex_bytes(const PageArray<double>& v) {
  std::string s;
  char b[3];
  for (std::size_t k = 0; k < v.size() * sizeof(double); ++k) {
    std::snprintf(b, sizeof b, "%02x", reinterpret_cast<const unsigned char*>(v.data())[k]);
    s += b;
  }
  return s;
}

// h5py, a separate libhdf5 user with no filter of its own, decodes /bodies/x through the
// plugin to exactly our bytes, and sees the strings and attributes.
TEST_F(CheckpointTest, H5pyReadsThroughThePlugin) {
  if (!have_h5py()) GTEST_SKIP() << "/usr/bin/python3 with h5py is not installed";
  const std::string path = write_small();
  const std::string script =
      "import h5py, sys; f = h5py.File(sys.argv[1], 'r'); x = f['bodies/x'][:]; "
      "print(x.astype('<f8').tobytes().hex()); print(repr(float(x.sum()))); "
      "print(f.attrs['step'], f.attrs['state_digest'], f['springs/xi'].shape[0]); "
      "print(f['fingerprint'][()].decode())";
  std::string out;
  ASSERT_EQ(shell(plugin_env() + "/usr/bin/python3 -c " + quote(script) + " " + quote(path), out), 0) << out;
  std::istringstream lines(out);
  std::string hex, sum, counts, fingerprint;
  std::getline(lines, hex);
  std::getline(lines, sum);
  std::getline(lines, counts);
  std::getline(lines, fingerprint);
  const EngineState& s = small_run().state;
  EXPECT_EQ(hex, hex_bytes(s.bodies.x));
  double total = 0;
  for (double x : s.bodies.x) total += x;
  EXPECT_NEAR(std::stod(sum), total, 1e-9 * total);  // numpy sums pairwise
  EXPECT_EQ(counts, std::to_string(s.step) + " " + std::to_string(small_run().digest) + " " +
                        std::to_string(s.springs.size()));
  EXPECT_EQ(fingerprint, build_fingerprint());
}

// h5dump opens the file (the user block is standard HDF5) and dumps compressed data.
TEST_F(CheckpointTest, H5dumpReadsThroughThePlugin) {
  std::string out;
  if (shell("command -v h5dump", out) != 0) GTEST_SKIP() << "h5dump is not installed";
  const std::string path = write_small();
  ASSERT_EQ(shell(plugin_env() + "h5dump -B -H " + quote(path), out), 0) << out;
  EXPECT_NE(out.find("USERBLOCK_SIZE 512"), std::string::npos) << out;
  EXPECT_NE(out.find("GROUP \"bodies\""), std::string::npos) << out;
  ASSERT_EQ(shell(plugin_env() + "h5dump -d /walls/spring_top " + quote(path), out), 0) << out;
  EXPECT_EQ(out.find("rror"), std::string::npos) << out;
  // Without the plugin the data cannot be decoded: the plugin really did the work above.
  const fs::path empty = dir_ / "no-plugins";
  fs::create_directories(empty);
  EXPECT_NE(shell("HDF5_PLUGIN_PATH=" + quote(empty.string()) + " h5dump -d /walls/spring_top " + quote(path), out),
            0);
}

// About 1000 grains: the file is smaller than the raw arrays; the ratio is printed.
TEST_F(CheckpointTest, CompressionBeatsRawSize) {
  const SavedRun r = run_scene(40, 26, 200);
  const std::string path = file("big.h5");
  const std::uint64_t size = write_checkpoint(path, r.state, meta_for(r));
  const std::uint64_t raw = raw_state_bytes(r.state);
  std::printf("[ checkpoint ] %zu bodies, %zu springs: raw %llu bytes, file %llu bytes, ratio %.2f\n",
              r.state.bodies.size(), r.state.springs.size(), static_cast<unsigned long long>(raw),
              static_cast<unsigned long long>(size), static_cast<double>(raw) / static_cast<double>(size));
  EXPECT_GT(r.state.bodies.size(), 990u);
  EXPECT_LT(size, raw);
  expect_same_state(r.state, read_checkpoint(path).state);
}

// 200 seeded random corruptions (1 to 8 bytes overwritten, or a cut) of a valid file: each
// read throws CheckpointError; none crashes or returns different data.
TEST_F(CheckpointTest, RandomCorruptionsAreRejected) {
  const std::string path = write_small();
  const std::vector<char> good = read_bytes(path);
  const Checkpoint truth = read_checkpoint(path);
  std::mt19937_64 rng(20240601);
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<char> bad = good;
    if (trial % 10 == 9) {
      bad.resize(rng() % good.size());
    } else {
      for (int k = 0, count = 1 + static_cast<int>(rng() % 8); k < count; ++k)
        bad[rng() % bad.size()] = static_cast<char>(rng());
    }
    write_bytes(path, bad);
    try {
      const Checkpoint c = read_checkpoint(path);
      EXPECT_EQ(bad, good) << "trial " << trial << " read a damaged file";  // only an unchanged file reads
      expect_same_state(truth.state, c.state);
    } catch (const CheckpointError&) {
    }
  }
}

// The filter keeps a compression context per thread (zstd_filter.c). Its frames must be
// ZSTD_compress's byte for byte, chunk after chunk (the context reused at other sizes and
// contents) and on another thread (a context of its own), and decode to the chunk.
TEST(ZstdFilter, ItsFramesAreThoseOfZstdCompressWhateverCameBefore) {
  const H5Z_func_t filter = dragsim_zstd_filter_class()->filter;
  const unsigned level = DRAGSIM_ZSTD_DEFAULT_LEVEL;
  std::mt19937_64 rng(5);
  auto chunk = [&](std::size_t bytes) {  // half noise, half runs: both kinds of match
    std::vector<unsigned char> c(bytes);
    for (std::size_t i = 0; i < bytes; ++i) c[i] = i % 4096 < 2048 ? static_cast<unsigned char>(rng()) : static_cast<unsigned char>(i / 64);
    return c;
  };
  auto through_filter = [&](const std::vector<unsigned char>& c) {
    std::size_t size = c.size();
    void* buf = H5allocate_memory(c.size(), 0);
    std::memcpy(buf, c.data(), c.size());
    const std::size_t n = filter(0, 1, &level, c.size(), &size, &buf);
    std::vector<unsigned char> frame(static_cast<unsigned char*>(buf), static_cast<unsigned char*>(buf) + n);
    H5free_memory(buf);
    return frame;
  };
  auto by_zstd = [&](const std::vector<unsigned char>& c) {
    std::vector<unsigned char> frame(ZSTD_compressBound(c.size()));
    frame.resize(ZSTD_compress(frame.data(), frame.size(), c.data(), c.size(), static_cast<int>(level)));
    return frame;
  };
  auto check = [&](const std::vector<unsigned char>& c) {
    const std::vector<unsigned char> frame = through_filter(c);
    EXPECT_EQ(frame, by_zstd(c)) << c.size() << " bytes";
    std::vector<unsigned char> back(c.size());
    EXPECT_EQ(ZSTD_decompress(back.data(), back.size(), frame.data(), frame.size()), c.size());
    EXPECT_EQ(back, c);
  };
  std::vector<std::vector<unsigned char>> chunks;
  for (const std::size_t bytes : {524288u, 1000u, 120856u, 7u, 524288u, 65536u}) chunks.push_back(chunk(bytes));
  for (const auto& c : chunks) check(c);
  std::thread other([&] {
    for (auto it = chunks.rbegin(); it != chunks.rend(); ++it) check(*it);
  });
  other.join();
}

// Where the compressed chunks lie: [offset, offset + size) in the file, for every chunk of
// every non-empty dataset (the zstd frames, as libhdf5 hands them to the filter).
std::vector<std::pair<std::uint64_t, std::uint64_t>> chunk_extents(const std::string& path) {
  register_zstd_filter();
  std::vector<std::pair<std::uint64_t, std::uint64_t>> extents;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  for (const char* name : {"bodies/x", "bodies/y", "bodies/vx", "bodies/vy", "bodies/omega", "bodies/fx", "bodies/fy",
                           "bodies/torque", "bodies/radius", "bodies/mass", "bodies/inv_mass", "bodies/inertia",
                           "bodies/image_x", "bodies/image_y", "walls/spring_bottom", "walls/spring_top",
                           "springs/first", "springs/second", "springs/xi", "external/body", "external/fx",
                           "external/fy"}) {
    const hid_t ds = H5Dopen2(file, name, H5P_DEFAULT);
    const hid_t space = H5Dget_space(ds);
    hsize_t chunks = 0;
    H5Dget_num_chunks(ds, space, &chunks);
    for (hsize_t k = 0; k < chunks; ++k) {
      hsize_t offset[1];
      unsigned mask;
      haddr_t addr;
      hsize_t size;
      H5Dget_chunk_info(ds, space, k, offset, &mask, &addr, &size);
      extents.emplace_back(512 + addr, size);  // addresses count from the superblock
    }
    H5Sclose(space);
    H5Dclose(ds);
  }
  H5Fclose(file);
  return extents;
}

// Damage behind the checksum (the header resealed to match) inside the zstd frames: our
// filter must reject or decode them, never crash. (Damaged HDF5 metadata is libhdf5's
// business; the checksum keeps it away from libhdf5, whose 1.10 parser over-reads on it.)
TEST_F(CheckpointTest, ResealedFrameCorruptionsNeverCrash) {
  const std::string path = write_small();
  const std::vector<char> good = read_bytes(path);
  const auto extents = chunk_extents(path);
  ASSERT_GE(extents.size(), 20u);
  std::mt19937_64 rng(99);
  int rejected = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<char> bad = good;
    const auto [offset, size] = extents[rng() % extents.size()];
    ASSERT_LE(offset + size, bad.size());
    ASSERT_EQ(std::memcmp(&bad[offset], "\x28\xb5\x2f\xfd", 4), 0) << "not a zstd frame at " << offset;
    for (int k = 0, count = 1 + static_cast<int>(rng() % 4); k < count; ++k)
      bad[offset + rng() % size] = static_cast<char>(rng());
    reseal(bad);
    write_bytes(path, bad);
    try {
      read_checkpoint(path);
    } catch (const CheckpointError& e) {
      ++rejected;
    }
  }
  // zstd frames carry no checksum of their own, so some damage decodes to other numbers.
  std::printf("[ checkpoint ] %d of 200 damaged frames rejected by the filter\n", rejected);
  EXPECT_GT(rejected, 0);
}

// A file whose arrays disagree (made with h5py behind our back, then resealed) is refused
// with the dataset named.
TEST_F(CheckpointTest, InconsistentLengthsNameTheDataset) {
  if (!have_h5py()) GTEST_SKIP() << "/usr/bin/python3 with h5py is not installed";
  const std::string path = write_small();
  const std::string script = "import h5py, sys; f = h5py.File(sys.argv[1], 'r+'); del f['bodies/vy']; "
                             "f['bodies/vy'] = [1.0, 2.0]; f.close()";
  std::string out;
  ASSERT_EQ(shell(plugin_env() + "/usr/bin/python3 -c " + quote(script) + " " + quote(path), out), 0) << out;
  std::vector<char> bytes = read_bytes(path);
  reseal(bytes);
  write_bytes(path, bytes);
  const std::string msg = read_error(path);
  EXPECT_NE(msg.find("/bodies/vy"), std::string::npos) << msg;
}

// Write and read times for a 15 000-body state (printed, not asserted: machines differ).
TEST_F(CheckpointTest, LargeStateTimings) {
  const SavedRun r = run_scene(150, 100, 20);
  const std::string path = file("large.h5");
  const auto t0 = std::chrono::steady_clock::now();
  const std::uint64_t size = write_checkpoint(path, r.state, meta_for(r));
  const auto t1 = std::chrono::steady_clock::now();
  const Checkpoint c = read_checkpoint(path);
  const auto t2 = std::chrono::steady_clock::now();
  using ms = std::chrono::duration<double, std::milli>;
  std::printf("[ checkpoint ] %zu bodies, %zu springs: raw %llu, file %llu bytes (ratio %.2f); "
              "write %.1f ms, read %.1f ms\n",
              r.state.bodies.size(), r.state.springs.size(), static_cast<unsigned long long>(raw_state_bytes(r.state)),
              static_cast<unsigned long long>(size),
              static_cast<double>(raw_state_bytes(r.state)) / static_cast<double>(size), ms(t1 - t0).count(),
              ms(t2 - t1).count());
  expect_same_state(r.state, c.state);
}

// The fingerprint is one line naming the format, byte order and the bit-fixing flags.
TEST_F(CheckpointTest, FingerprintNamesTheBuild) {
  const std::string f = build_fingerprint();
  std::printf("[ checkpoint ] fingerprint: %s\n", f.c_str());
  EXPECT_EQ(f.rfind("dragsim-ckpt v1; little-endian; double 8", 0), 0u) << f;
  EXPECT_EQ(f.find('\n'), std::string::npos);
  EXPECT_NE(f.find("-ffp-contract=off"), std::string::npos) << f;
}

}  // namespace

// Files the body fuzzer (tests/fuzz/fuzz_checkpoint_body.cpp) made on 2026-12-15: whole,
// validly sealed checkpoints whose /bodies/inv_mass libhdf5 1.10.8 would read past its
// buffers (a filter message turned to an unknown type, so the zstd chunk is read as raw
// data; a chunk whose filter mask skips zstd; a valid zstd frame shorter than its chunk).
// Each is refused before libhdf5 decodes the chunk, naming the dataset and the cause.
TEST(CheckpointFuzzRegressions, ChunksNotStoredAsWrittenAreRefusedBeforeDecoding) {
  const std::string dir = std::string(DRAGSIM_SOURCE_DIR) + "/tests/fuzz/regressions/";
  const std::pair<const char*, const char*> cases[] = {
      {"chunk_read_unfiltered.h5", "its filters are not shuffle then zstd"},
      {"chunk_filter_mask.h5", "a chunk skips a filter"},
      {"short_zstd_frame.h5", "a chunk's zstd frame does not hold a whole chunk"}};
  for (const auto& [file, cause] : cases) {
    try {
      read_checkpoint(dir + file);
      ADD_FAILURE() << file << " was read";
    } catch (const CheckpointError& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find("dataset /bodies/inv_mass is not stored as dragsim stores it: " + std::string(cause)),
                std::string::npos)
          << file << ": " << message;
    }
  }
}

// The arithmetic contract leaves out what does not fix the bits (the compiler and its
// version, the optimisation level) and keeps what does (format, byte order, type sizes,
// contraction and fast-math flags, the FPU mode).
TEST(CheckpointFingerprint, ArithmeticContractIgnoresTheCompilerOnly) {
  const std::string gcc = "dragsim-ckpt v1; little-endian; double 8; long 8; gcc 12.2.0; flags -O2 -ffp-contract=off "
                          "-fno-fast-math -msse2 -mfpmath=sse; flt-eval 0; sse2";
  auto with = [&](const std::string& from, const std::string& to) {
    std::string f = gcc;
    f.replace(f.find(from), from.size(), to);
    return f;
  };
  EXPECT_EQ(arithmetic_contract(gcc), "dragsim-ckpt v1; little-endian; double 8; long 8; flags -ffp-contract=off "
                                      "-fno-fast-math -msse2 -mfpmath=sse; flt-eval 0; sse2");
  EXPECT_EQ(arithmetic_contract(with("gcc 12.2.0", "clang 14.0.6 ")), arithmetic_contract(gcc));
  EXPECT_EQ(arithmetic_contract(with("-O2", "-O3")), arithmetic_contract(gcc));
  EXPECT_EQ(arithmetic_contract(with("-O2", "-O0 -g -DNDEBUG")), arithmetic_contract(gcc));  // a Debug build
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"little-endian", "big-endian"},
                                 {"v1;", "v2;"},
                                 {"-ffp-contract=off ", ""},
                                 {"-fno-fast-math", "-ffast-math"},
                                 {"-msse2 -mfpmath=sse", "-mfpmath=387"},
                                 {"flt-eval 0", "flt-eval 2"},
                                 {"; sse2", "; sse2; fast-math"}})
    EXPECT_NE(arithmetic_contract(with(from, to)), arithmetic_contract(gcc)) << from << " -> " << to;
  EXPECT_EQ(arithmetic_contract(build_fingerprint()).find("gcc "), std::string::npos);
}
