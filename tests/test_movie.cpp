// dragsim movie: the rasteriser's shapes against exact lattice counts and their areas, frames
// drawn where the bodies are (periodic images on both sides, the tracer at its position),
// and whole movies through ffmpeg: ffprobe's frame count and size, decoded frames against
// frames rendered here from states replayed independently, and the refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "checkpoint/errors.hpp"
#include "engine/simulation.hpp"
#include "replay/movie.hpp"
#include "replay/raster.hpp"
#include "replay/replay.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::sh;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

constexpr Rgb kRed{255, 0, 0}, kWhite{255, 255, 255};
constexpr double kPi = 3.14159265358979323846;

long count_of(const Image& im, Rgb c) {
  long n = 0;
  for (int j = 0; j < im.height(); ++j)
    for (int i = 0; i < im.width(); ++i) n += im.at(i, j) == c;
  return n;
}

// The pixel under box point (x, y).
Rgb pixel_at(const Image& im, const FrameLayout& L, double x, double y) {
  return im.at(static_cast<int>(std::floor(L.px(x))), static_cast<int>(std::floor(L.py(y))));
}

// The run: a 40 x 20 box (2:1, as the paper's 210 x 105), 600 steps, checkpoints every 200.
constexpr long kFrom = 250, kTo = 550, kEvery = 100, kFrames = 4;

class Movie : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("movie");
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + run() +
                 " --quiet --steps 600 --set box.lx=40 --set box.ly=20 --set tracer.diameter=6 --set tracer.force=1"
                 " --set output.checkpoint_every=200"),
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static std::string run() { return (root_ / "run").string(); }
  static std::string movie_args(const std::string& out, const std::string& extra = "") {
    return kBinary + " movie " + run() + " --from " + std::to_string(kFrom) + " --to " + std::to_string(kTo) +
           " --every " + std::to_string(kEvery) + " --size 320x160 --out " + out + " " + extra;
  }
  // Every frame of a movie, decoded to RGB24 by ffmpeg.
  static std::string decoded(const std::string& mp4) {
    const std::string raw = mp4 + ".rgb";
    EXPECT_EQ(sh("ffmpeg -v error -y -i " + mp4 + " -f rawvideo -pix_fmt rgb24 " + raw), 0);
    return dragsim_test::slurp(raw);
  }
  static fs::path root_;
};
fs::path Movie::root_;

// Mean absolute difference of luma (BT.601 weights) between decoded frame k and an image:
// luma, as yuv420p keeps it at full resolution and halves only the colour.
double luma_difference(const std::string& frames, int k, const Image& im) {
  const std::size_t n = im.bytes();
  if (frames.size() < (k + 1) * n) return 1e9;
  auto luma = [](const unsigned char* p) { return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]; };
  const auto* decoded = reinterpret_cast<const unsigned char*>(frames.data()) + k * n;
  double sum = 0.0;
  for (std::size_t b = 0; b < n; b += 3) sum += std::fabs(luma(decoded + b) - luma(im.data() + b));
  return sum / (n / 3);
}

}  // namespace

// A disk paints exactly the pixels whose centres lie within its radius (checked pixel by
// pixel), which number pi r^2 to within 1%; a half-pixel disk on a pixel centre is one pixel.
TEST_F(Movie, DiskPaintsThePixelsWhoseCentresItCovers) {
  Image im(120, 100, kWhite);
  const double cx = 60.3, cy = 47.8, r = 31.7;
  im.fill_disk(cx, cy, r, kRed);
  long inside = 0;
  for (int j = 0; j < im.height(); ++j)
    for (int i = 0; i < im.width(); ++i) {
      const bool in = (i + 0.5 - cx) * (i + 0.5 - cx) + (j + 0.5 - cy) * (j + 0.5 - cy) <= r * r;
      inside += in;
      ASSERT_EQ(im.at(i, j) == kRed, in) << "pixel " << i << "," << j;
    }
  EXPECT_NEAR(static_cast<double>(inside), kPi * r * r, 0.01 * kPi * r * r);
  Image one(9, 9, kWhite);
  one.fill_disk(4.5, 4.5, 0.5, kRed);
  EXPECT_EQ(count_of(one, kRed), 1);
  EXPECT_EQ(one.at(4, 4), kRed);
  // Clipped: only the clip rectangle's pixels change.
  Image clipped(40, 40, kWhite);
  clipped.set_clip(10, 10, 20, 20);
  clipped.fill_disk(20, 20, 15, kRed);
  EXPECT_EQ(count_of(clipped, kRed), 100);
}

// A thick segment covers length x width plus its round ends, a ring the annulus (2%).
TEST_F(Movie, SegmentAndRingCoverTheirAreas) {
  Image im(200, 120, kWhite);
  const double x0 = 20.2, y0 = 30.7, x1 = 170.9, y1 = 90.1, w = 6.4;
  im.fill_segment(x0, y0, x1, y1, w, kRed);
  const double length = std::hypot(x1 - x0, y1 - y0), area = length * w + kPi * w * w / 4;
  EXPECT_NEAR(static_cast<double>(count_of(im, kRed)), area, 0.02 * area);
  EXPECT_EQ(im.at(static_cast<int>(0.5 * (x0 + x1)), static_cast<int>(0.5 * (y0 + y1))), kRed);
  EXPECT_EQ(im.at(static_cast<int>(x0), static_cast<int>(y1)), kWhite);
  Image ring(120, 120, kWhite);
  ring.fill_ring(60.2, 59.6, 40.0, 33.5, kRed);
  const double annulus = kPi * (40.0 * 40.0 - 33.5 * 33.5);
  EXPECT_NEAR(static_cast<double>(count_of(ring, kRed)), annulus, 0.02 * annulus);
  EXPECT_EQ(ring.at(60, 59), kWhite);  // the hole
}

// Glyphs by their set cells: '1' has 10, at scale 2 each cell is 2 x 2; a character the font
// lacks is a hollow 5 x 7 box (20 cells).
TEST_F(Movie, FontDrawsItsGlyphsCellByCell) {
  Image im(40, 20, kWhite);
  EXPECT_EQ(im.draw_text(1, 1, "1", 1, kRed), 6);
  EXPECT_EQ(count_of(im, kRed), 10);
  Image big(40, 20, kWhite);
  big.draw_text(1, 1, "1", 2, kRed);
  EXPECT_EQ(count_of(big, kRed), 40);
  Image unknown(40, 20, kWhite);
  unknown.draw_text(1, 1, "@", 1, kRed);
  EXPECT_EQ(count_of(unknown, kRed), 20);
  EXPECT_EQ(viridis(0.0), (Rgb{68, 1, 84}));
  EXPECT_EQ(viridis(1.0), (Rgb{253, 231, 37}));
  EXPECT_EQ(viridis(2.0), viridis(1.0));
}

// The 2:1 box fills a 320 x 160 frame below the 10-pixel label band; the tracer is drawn at
// its position with its radius, a grain crossing x = 0 shows on both sides, one crossing
// y = 0 shows at the top only when y is periodic, walls are grey bars, and nothing is
// painted outside the box.
TEST_F(Movie, BodiesAreDrawnWhereTheyAreWithTheirPeriodicImages) {
  FrameState f;
  f.box_x = 40;
  f.box_y = 20;
  f.has_tracer = true;
  f.walls = false;
  // tracer; a grain across x = 0; a grain across y = 0; a grain in the middle
  f.x = {12.3, 0.2, 25.0, 30.0};
  f.y = {8.1, 10.0, 0.1, 12.0};
  f.radius = {3.0, 0.5, 0.5, 0.5};
  f.speed = {0.0, 0.5, 1.0, 0.25};
  FrameStyle style;
  style.speed_max = 1.0;
  Image im(320, 160);
  render_frame(f, style, im);
  const FrameLayout L = frame_layout(320, 160, 40, 20);
  EXPECT_EQ(L.band, 10);
  EXPECT_DOUBLE_EQ(L.scale, 7.5);
  EXPECT_DOUBLE_EQ(L.left, 10.0);
  EXPECT_DOUBLE_EQ(L.top, 10.0);
  EXPECT_EQ(pixel_at(im, L, 12.3, 8.1), kTracerFill);
  EXPECT_EQ(pixel_at(im, L, 12.3 + 2.0, 8.1), kTracerFill);
  EXPECT_EQ(pixel_at(im, L, 12.3, 8.1 - 2.5), kTracerFill);
  EXPECT_NE(pixel_at(im, L, 12.3 + 3.4, 8.1), kTracerFill);
  EXPECT_NE(pixel_at(im, L, 12.3, 8.1 + 3.4), kTracerFill);
  // The tracer's pixels lie within its radius, and cover its area (the outline included).
  long tracer = 0;
  for (int j = 0; j < im.height(); ++j)
    for (int i = 0; i < im.width(); ++i) {
      const Rgb c = im.at(i, j);
      const bool outline = c == Rgb{0, 0, 0} && std::hypot(i + 0.5 - L.px(12.3), j + 0.5 - L.py(8.1)) < 3.0 * L.scale;
      if (c == kTracerFill || outline) {
        ++tracer;
        EXPECT_LE(std::hypot(i + 0.5 - L.px(12.3), j + 0.5 - L.py(8.1)), 3.0 * L.scale) << i << "," << j;
      }
    }
  const double tracer_area = kPi * std::pow(3.0 * L.scale, 2);
  EXPECT_NEAR(static_cast<double>(tracer), tracer_area, 0.02 * tracer_area);
  EXPECT_EQ(pixel_at(im, L, 0.1, 10.0), viridis(0.5));
  EXPECT_EQ(pixel_at(im, L, 39.85, 10.0), viridis(0.5));   // its image on the right
  EXPECT_EQ(pixel_at(im, L, 25.0, 0.05), viridis(1.0));
  EXPECT_EQ(pixel_at(im, L, 25.0, 19.8), viridis(1.0));    // its image at the top
  EXPECT_EQ(pixel_at(im, L, 30.0, 12.0), viridis(0.25));
  EXPECT_EQ(im.at(5, 85), kWhite);   // the margin left of the box stays blank
  EXPECT_EQ(im.at(314, 85), kWhite);

  f.walls = true;
  Image walled(320, 160);
  render_frame(f, style, walled);
  EXPECT_EQ(pixel_at(walled, L, 20.0, 19.95), kWallFill);
  EXPECT_EQ(pixel_at(walled, L, 20.0, 0.05), kWallFill);
  EXPECT_EQ(pixel_at(walled, L, 25.0, 19.7), kWhite);  // no image across a wall
}

// The engine's state as a frame: speeds in the tracer's frame, and the force network's
// contact across the periodic edge as a segment to the neighbour's nearest image, drawn on
// both sides of the box with the colour of |f_n| / <|f_n|> = 1.
TEST_F(Movie, EngineStatesGiveTracerFrameSpeedsAndChainsAcrossTheEdge) {
  Model m;
  m.box_x = 40;
  m.box_y = 20;
  Bodies b;
  b.add(20.0, 10.0, 4.0, 16.0);  // tracer
  b.add(0.3, 10.0, 1.0, 1.0);    // these two touch across x = 0 (0.7 apart)
  b.add(39.6, 10.0, 1.0, 1.0);
  b.vx = {0.2, -0.1, 0.5};
  b.vy = {0.0, 0.3, 0.0};
  const Simulation sim(m, b, true);
  const FrameState f = frame_state(sim, true);
  ASSERT_EQ(f.speed.size(), 3u);
  EXPECT_DOUBLE_EQ(f.speed[0], 0.0);
  EXPECT_DOUBLE_EQ(f.speed[1], std::hypot(-0.3, 0.3));
  EXPECT_DOUBLE_EQ(f.speed[2], 0.3);
  ASSERT_EQ(f.chains.size(), 1u);
  EXPECT_DOUBLE_EQ(f.chains[0].x1, 0.3);
  EXPECT_NEAR(f.chains[0].x2, -0.4, 1e-12);
  EXPECT_DOUBLE_EQ(f.chains[0].load, 1.0);
  FrameStyle style;
  style.color = MovieColor::force;
  Image im(320, 160);
  render_frame(f, style, im);
  const FrameLayout L = frame_layout(320, 160, 40, 20);
  const Rgb chain = viridis(1.0 / style.load_max);
  EXPECT_EQ(pixel_at(im, L, 0.15, 10.02), chain);
  EXPECT_EQ(pixel_at(im, L, 39.8, 10.02), chain);
  EXPECT_EQ(pixel_at(im, L, 0.3, 10.4), kForceGrainFill);  // the grain beside the line
  EXPECT_EQ(pixel_at(im, L, 20.0, 10.0), kTracerFill);
}

// The colour scale's rule: the first frame's 99th percentile of the grains' speeds, the
// tracer's left out; the largest when that is 0; 1 when nothing moves.
TEST_F(Movie, SpeedScaleIsTheGrainsNinetyNinthPercentile) {
  FrameState f;
  f.has_tracer = true;
  f.speed = {1000.0};
  for (int i = 0; i <= 100; ++i) f.speed.push_back(100 - i);
  EXPECT_DOUBLE_EQ(speed_scale(f), 99.0);
  f.speed.assign(102, 0.0);
  f.speed[0] = 5.0;
  f.speed[7] = 3.0;
  EXPECT_DOUBLE_EQ(speed_scale(f), 3.0);
  f.speed[7] = 0.0;
  EXPECT_DOUBLE_EQ(speed_scale(f), 1.0);
}

// A movie has the frames and the size asked for (ffprobe), leaves no temporary file, and
// its frames are the states replayed here, rendered here: each decoded frame is close to
// its own rendering (H.264 is lossy) and far from the same bodies mirrored.
TEST_F(Movie, FramesAreTheReplayedStatesInBothColourModes) {
  for (const std::string color : {"speed", "force"}) {
    SCOPED_TRACE(color);
    const fs::path folder = root_ / ("movie_" + color);
    const std::string out = (folder / "run.mp4").string();
    int code = -1;
    const std::string said = output_of(movie_args(out, "--color " + color), &code);
    ASSERT_EQ(code, 0) << said;
    EXPECT_NE(said.find("movie: frames: 4/4"), std::string::npos) << said;
    const std::string probe = output_of("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                                        "stream=nb_read_frames,width,height -of csv=p=0 " + out);
    EXPECT_EQ(probe, "320,160," + std::to_string(kFrames) + "\n");
    for (const auto& e : fs::directory_iterator(folder)) EXPECT_EQ(e.path().filename(), "run.mp4");
    const std::string frames = decoded(out);
    ASSERT_EQ(frames.size(), static_cast<std::size_t>(kFrames) * 320 * 160 * 3);
    FrameStyle style;
    style.color = color == "force" ? MovieColor::force : MovieColor::speed;
    for (long k = 0; k < kFrames; ++k) {
      ReplayedState r = replay_to(run(), kFrom + k * kEvery, 1, true);
      FrameState f = frame_state(r.sim, style.color == MovieColor::force);
      if (k == 0) style.speed_max = speed_scale(f);
      Image own(320, 160), mirrored(320, 160);
      render_frame(f, style, own);
      // The same bodies mirrored left to right: the same colours, elsewhere.
      for (double& x : f.x) x = f.box_x - x;
      for (ChainSegment& c : f.chains) c.x1 = f.box_x - c.x1, c.x2 = f.box_x - c.x2;
      render_frame(f, style, mirrored);
      const double near = luma_difference(frames, k, own), far = luma_difference(frames, k, mirrored);
      std::printf("frame %ld: luma difference %.2f from its rendering, %.2f from the mirrored one\n", k, near, far);
      EXPECT_LT(near, 5.0) << "frame " << k;  // measured: 2.2 (force) to 2.9 (speed)
      EXPECT_GT(far, 3.0 * near) << "frame " << k;
    }
  }
}

// Refusals exit 2 naming the problem, before any replay or file: a window past the run's
// end, an odd size, an unknown colour, a file that is not .mp4, ffmpeg missing from the PATH.
TEST_F(Movie, BadInputsExitTwoNamingTheProblem) {
  const fs::path empty = root_ / "empty_path";
  fs::create_directories(empty);
  const std::string out = (root_ / "refused" / "run.mp4").string();
  const std::string bin = kBinary + " movie " + run() + " --out " + out;
  const struct {
    std::string command, message;
  } cases[] = {
      {bin + " --from 250 --to 5000 --size 320x160", "beyond the run's last step 600"},
      {bin + " --from 0 --to 300 --size 320x160", "step 1 or later"},
      {bin + " --from 250 --to 350 --size 321x160", "--size 321x160: the width and height must be even"},
      {bin + " --from 250 --to 350 --size 320by160", "--size must be WIDTHxHEIGHT"},
      {bin + " --from 250 --to 350 --size 320x160 --color heat", "--color must be speed"},
      {kBinary + " movie " + run() + " --from 250 --to 350 --out x.avi", "--out must name an .mp4 file"},
      {"PATH=" + empty.string() + " " + bin + " --from 250 --to 350 --size 320x160",
       "ffmpeg was not found on the PATH"},
  };
  for (const auto& c : cases) {
    int code = -1;
    const std::string said = output_of(c.command, &code);
    EXPECT_EQ(code, 2) << c.command << "\n" << said;
    EXPECT_NE(said.find(c.message), std::string::npos) << c.command << "\n" << said;
    EXPECT_NE(said.find("input error"), std::string::npos) << said;
  }
  EXPECT_FALSE(fs::exists(root_ / "refused"));
}

// An encoder that fails, or is killed, leaves the old file as it was and no temporary beside
// it; dragsim exits 1 saying what ffmpeg said or what became of it.
TEST_F(Movie, FailedOrKilledEncoderLeavesNoBrokenFile) {
  const struct {
    std::string name, script, message;
  } encoders[] = {
      {"failing", "head -c 1000 >/dev/null\necho 'encoder exploded' >&2\nexit 3\n", "encoder exploded"},
      {"killed", "head -c 1000 >/dev/null\nkill -9 $$\n", "killed by signal 9"},
  };
  for (const auto& e : encoders) {
    SCOPED_TRACE(e.name);
    const fs::path bin = root_ / ("ffmpeg_" + e.name);
    fs::create_directories(bin);
    { std::ofstream(bin / "ffmpeg") << "#!/bin/sh\n" << e.script; }
    fs::permissions(bin / "ffmpeg", fs::perms::owner_all);
    const fs::path folder = root_ / ("movie_" + e.name);
    fs::create_directories(folder);
    const std::string out = (folder / "run.mp4").string();
    { std::ofstream(out) << "the previous movie"; }
    int code = -1;
    const std::string said = output_of("PATH=" + bin.string() + ":/usr/bin:/bin " + movie_args(out), &code);
    EXPECT_EQ(code, 1) << said;
    EXPECT_NE(said.find(e.message), std::string::npos) << said;
    EXPECT_NE(said.find("run.mp4 was not written"), std::string::npos) << said;
    EXPECT_EQ(dragsim_test::slurp(out), "the previous movie");
    for (const auto& f : fs::directory_iterator(folder)) EXPECT_EQ(f.path().filename(), "run.mp4");
  }
}
