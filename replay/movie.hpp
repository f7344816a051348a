// `dragsim movie`: a video of a replayed window, one frame every N steps from one replay
// pass, drawn by replay/raster.hpp and encoded by ffmpeg (H.264, yuv420p) from raw RGB24
// frames on its stdin. Grains are disks at their true radii, coloured by their speed in the
// tracer's frame or drawn grey under the force chains; the tracer is red with an outline.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "replay/observer.hpp"
#include "replay/progress_line.hpp"
#include "replay/raster.hpp"

namespace dragsim {

enum class MovieColor { speed, force };

// The fixed colours of a frame (the scale's colours are viridis).
constexpr Rgb kTracerFill{220, 50, 47};
constexpr Rgb kWallFill{110, 110, 110};
constexpr Rgb kForceGrainFill{72, 72, 72};  // grains under the force chains

struct MovieOptions {
  std::string dir;
  long from = 0, to = 0, every = 100;  // frames at from, from + every, ... <= to
  std::string out;                     // .mp4; default DIR/movie/movie_<from>_<to>.mp4
  std::string color = "speed";         // speed or force
  std::string size = "1920x960";       // WIDTHxHEIGHT, both even (yuv420p)
  double fps = 30.0;
  int threads = 1;
};

// Where the box lies in a frame: fitted, aspect kept, centred below a label band at the top.
struct FrameLayout {
  int width = 0, height = 0;
  int band = 0;         // label band height, pixels
  int font_scale = 1;   // pixels per font cell
  double scale = 0.0;   // pixels per d
  double left = 0.0, top = 0.0;  // pixel position of the box corner (0, box_y)
  double box_x = 0.0, box_y = 0.0;
  double px(double x) const { return left + x * scale; }
  double py(double y) const { return top + (box_y - y) * scale; }  // y up in the box
};
FrameLayout frame_layout(int width, int height, double box_x, double box_y);

// A contact of the force network, from the first body's centre to the second's (minimum
// image, so the end may lie outside the box), with load = |f_n| / <|f_n|> over the frame.
struct ChainSegment {
  double x1, y1, x2, y2, load;
};

// What a frame shows, taken from the engine (or built by hand in tests). Body 0 is the
// tracer when has_tracer; speed is |v - V_tracer| (|v| without a tracer).
struct FrameState {
  long step = 0;
  double time = 0.0;
  double box_x = 0.0, box_y = 0.0;
  bool walls = true;  // flat walls at y = 0 and box_y; otherwise y is periodic
  bool has_tracer = false;
  std::vector<double> x, y, radius, speed;
  std::vector<ChainSegment> chains;  // only when asked for
};
FrameState frame_state(const Simulation& sim, bool with_chains);

// The colour scale, fixed over a movie. Speed: 0 to speed_max (d/tau), clipped above.
// Force: chains coloured 0 to load_max in units of <|f_n|>, width 0.2 d per <|f_n|> (at
// least a pixel, at most load_max's).
struct FrameStyle {
  MovieColor color = MovieColor::speed;
  double speed_max = 1.0;
  double load_max = 4.0;
};
// The speed scale's rule: the 99th percentile of the grains' speeds (tracer excluded) in
// this frame; the largest speed when that is 0; 1 d/tau when every grain is at rest.
double speed_scale(const FrameState& frame);

// Draws the frame into `image` (its size sets the layout). A body crossing a periodic
// boundary is drawn on both sides; walls, when present, as grey bars on the box's edges.
void render_frame(const FrameState& frame, const FrameStyle& style, Image& image);

// Parses "WIDTHxHEIGHT" (both even, 16 to 8192); throws InputError naming the problem.
void parse_frame_size(const std::string& text, int& width, int& height);

// Encodes frames through ffmpeg into `out`, written under a temporary name in the same
// folder and renamed over `out` only when ffmpeg succeeded: a failed or killed encoder
// leaves no partial `out`. Throws InputError when ffmpeg is not on the PATH, RunFailure
// (with ffmpeg's own message) when it fails.
class VideoEncoder {
 public:
  VideoEncoder(const std::string& out, int width, int height, double fps);
  ~VideoEncoder();  // without finish(): stops ffmpeg and removes the temporary file
  VideoEncoder(const VideoEncoder&) = delete;
  VideoEncoder& operator=(const VideoEncoder&) = delete;
  void write(const Image& frame);
  void finish();
  static std::string find_ffmpeg();  // its path on the PATH; InputError when absent

 private:
  [[noreturn]] void fail(const std::string& what);  // throws RunFailure with ffmpeg's message
  void abandon();  // stops ffmpeg, removes the temporary file and the log
  std::string out_, temporary_, log_;
  int width_, height_;
  int pipe_ = -1;
  long pid_ = -1;
  bool finished_ = false;
  void (*old_sigpipe_)(int) = nullptr;  // SIGPIPE is ignored while ffmpeg reads our pipe
};

// The movie's frames as an observer of one replay pass.
class MovieObserver : public Observer {
 public:
  MovieObserver(const MovieOptions& options, MovieColor color, int width, int height);
  long next_step(long now) const override { return steps_.next(now); }
  void observe(const std::string& dir, const Simulation& sim) override;
  void finish();  // closes the encoder (the file appears under its name)
  long frames() const { return frames_; }
  const FrameStyle& style() const { return style_; }

 private:
  MovieOptions o_;
  SampleSteps steps_;
  FrameStyle style_;
  Image image_;
  std::unique_ptr<VideoEncoder> encoder_;  // opened at the first frame
  long frames_ = 0, total_ = 0;
  ProgressLine progress_{"movie: frames", 0};
};

// `dragsim movie DIR --from K1 --to K2 ...`. Returns the exit code.
int movie_command(const MovieOptions& options);

}  // namespace dragsim
