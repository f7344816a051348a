#include "replay/movie.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>

#include "checkpoint/errors.hpp"

extern char** environ;  // handed on to ffmpeg

namespace dragsim {
namespace fs = std::filesystem;

namespace {

constexpr Rgb kInk{0, 0, 0}, kPaper{255, 255, 255};
constexpr Rgb kForceBackground{16, 16, 16};

// Calls draw(dx, dy) for each periodic image of a shape spanning [x0, x1] x [y0, y1] that
// reaches into the box: the shape itself, and its copies one box over where it crosses an
// edge (x always periodic; y only without walls).
template <class Draw>
void for_each_image(const FrameState& f, double x0, double x1, double y0, double y1, Draw draw) {
  for (double dx : {0.0, -f.box_x, f.box_x}) {
    if (x1 + dx < 0.0 || x0 + dx > f.box_x) continue;
    for (double dy : {0.0, -f.box_y, f.box_y}) {
      if (dy != 0.0 && f.walls) continue;
      if (y1 + dy < 0.0 || y0 + dy > f.box_y) continue;
      draw(dx, dy);
    }
  }
}

std::string format(const char* fmt, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

void draw_label(const FrameState& f, const FrameStyle& style, const FrameLayout& L, Image& image) {
  const int k = L.font_scale, text_top = (L.band - 7 * k) / 2, margin = 2 * k;
  char left[96];
  std::snprintf(left, sizeof left, "step %ld  t = %.2f tau", f.step, f.time);
  image.draw_text(margin, text_top, left, k, kInk);
  // The colour bar at the right: title, 0, the gradient, the top of the scale.
  const bool speed = style.color == MovieColor::speed;
  const std::string title = speed ? (f.has_tracer ? "|v-V| d/tau" : "|v| d/tau") : "|fn|/<|fn|>";
  const std::string top = format("%.3g", speed ? style.speed_max : style.load_max);
  const int bar = 40 * k, gap = 6 * k;
  const int total = Image::text_width(title, k) + gap + Image::text_width("0", k) + k + bar + 2 * k +
                    Image::text_width(top, k);
  int x = L.width - margin - total;
  x += image.draw_text(x, text_top, title, k, kInk) + gap;
  x += image.draw_text(x, text_top, "0", k, kInk) + k;
  for (int i = 0; i < bar; ++i)
    image.fill_rect(x + i, text_top, x + i + 1, text_top + 7 * k, viridis(i / static_cast<double>(bar - 1)));
  x += bar + 2 * k;
  image.draw_text(x, text_top, top, k, kInk);
}

}  // namespace

FrameLayout frame_layout(int width, int height, double box_x, double box_y) {
  FrameLayout L;
  L.width = width;
  L.height = height;
  L.box_x = box_x;
  L.box_y = box_y;
  L.font_scale = std::max(1, std::min(height / 240, width / 480));
  L.band = 10 * L.font_scale;
  const double room = height - L.band;
  L.scale = std::min(width / box_x, room / box_y);
  L.left = 0.5 * (width - box_x * L.scale);
  L.top = L.band + 0.5 * (room - box_y * L.scale);
  return L;
}

FrameState frame_state(const Simulation& sim, bool with_chains) {
  const Bodies& b = sim.bodies();
  const Model& m = sim.model();
  FrameState f;
  f.step = sim.step_count();
  f.time = sim.time();
  f.box_x = m.box_x;
  f.box_y = m.box_y;
  f.walls = m.has_walls();
  f.has_tracer = sim.has_tracer();
  f.x.assign(b.x.begin(), b.x.end());
  f.y.assign(b.y.begin(), b.y.end());
  f.radius.assign(b.radius.begin(), b.radius.end());
  const double vx0 = f.has_tracer ? b.vx[0] : 0.0, vy0 = f.has_tracer ? b.vy[0] : 0.0;
  f.speed.resize(b.size());
  for (std::size_t i = 0; i < b.size(); ++i) f.speed[i] = std::hypot(b.vx[i] - vx0, b.vy[i] - vy0);
  if (with_chains) {
    std::vector<ChainContact> chain;
    sim.force_chain(chain);
    double sum = 0.0;
    for (const ChainContact& c : chain) sum += std::fabs(c.normal_force);
    const double mean = chain.empty() ? 0.0 : sum / chain.size();
    for (const ChainContact& c : chain) {
      double dx, dy;
      sim.separation(c.second, c.first, dx, dy);
      f.chains.push_back({b.x[c.first], b.y[c.first], b.x[c.first] + dx, b.y[c.first] + dy,
                          mean > 0.0 ? std::fabs(c.normal_force) / mean : 0.0});
    }
  }
  return f;
}

double speed_scale(const FrameState& f) {
  std::vector<double> v(f.speed.begin() + (f.has_tracer && !f.speed.empty() ? 1 : 0), f.speed.end());
  if (v.empty()) return 1.0;
  const auto k = v.begin() + static_cast<std::ptrdiff_t>(0.99 * (v.size() - 1));
  std::nth_element(v.begin(), k, v.end());
  if (*k > 0.0) return *k;
  const double top = *std::max_element(v.begin(), v.end());
  return top > 0.0 ? top : 1.0;
}

void render_frame(const FrameState& f, const FrameStyle& style, Image& image) {
  const FrameLayout L = frame_layout(image.width(), image.height(), f.box_x, f.box_y);
  const bool force = style.color == MovieColor::force;
  const double s = L.scale;
  image.clear_clip();
  image.fill(kPaper);
  // The box's pixels: those whose centres lie in it.
  const int i0 = static_cast<int>(std::ceil(L.left - 0.5)), i1 = static_cast<int>(std::ceil(L.left + f.box_x * s - 0.5));
  const int j0 = static_cast<int>(std::ceil(L.top - 0.5)), j1 = static_cast<int>(std::ceil(L.top + f.box_y * s - 0.5));
  image.set_clip(i0, j0, i1, j1);
  image.fill(force ? kForceBackground : kPaper);
  const std::size_t grains = f.has_tracer ? 1 : 0;
  for (std::size_t i = grains; i < f.x.size(); ++i) {
    const double r = f.radius[i];
    const Rgb c = force ? kForceGrainFill : viridis(f.speed[i] / style.speed_max);
    for_each_image(f, f.x[i] - r, f.x[i] + r, f.y[i] - r, f.y[i] + r,
                   [&](double dx, double dy) { image.fill_disk(L.px(f.x[i] + dx), L.py(f.y[i] + dy), r * s, c); });
  }
  if (force)
    for (const ChainSegment& c : f.chains) {
      const double load = std::min(c.load, style.load_max);
      const double width = std::min(std::max(1.0, 0.2 * load * s), 0.2 * style.load_max * s);
      const Rgb colour = viridis(load / style.load_max);
      for_each_image(f, std::min(c.x1, c.x2), std::max(c.x1, c.x2), std::min(c.y1, c.y2), std::max(c.y1, c.y2),
                     [&](double dx, double dy) {
                       image.fill_segment(L.px(c.x1 + dx), L.py(c.y1 + dy), L.px(c.x2 + dx), L.py(c.y2 + dy), width,
                                          colour);
                     });
    }
  if (f.has_tracer && !f.x.empty()) {  // over the chains that end at its centre
    const double r = f.radius[0], outline = std::max(1.5, 0.15 * s);
    for_each_image(f, f.x[0] - r, f.x[0] + r, f.y[0] - r, f.y[0] + r, [&](double dx, double dy) {
      image.fill_disk(L.px(f.x[0] + dx), L.py(f.y[0] + dy), r * s, kTracerFill);
      image.fill_ring(L.px(f.x[0] + dx), L.py(f.y[0] + dy), r * s, r * s - outline, force ? kPaper : kInk);
    });
  }
  if (f.walls) {
    const double t = std::max(2.0, 0.3 * s);
    image.fill_rect(L.left, L.top, L.left + f.box_x * s, L.top + t, kWallFill);
    image.fill_rect(L.left, L.top + f.box_y * s - t, L.left + f.box_x * s, L.top + f.box_y * s, kWallFill);
  }
  image.clear_clip();
  draw_label(f, style, L, image);
}

void parse_frame_size(const std::string& text, int& width, int& height) {
  std::smatch m;
  static const std::regex pattern("([0-9]{1,5})x([0-9]{1,5})");
  if (!std::regex_match(text, m, pattern))
    throw InputError("--size must be WIDTHxHEIGHT in pixels, like 1920x960 (got '" + text + "')");
  width = std::stoi(m[1]);
  height = std::stoi(m[2]);
  if (width % 2 || height % 2)
    throw InputError("--size " + text + ": the width and height must be even (H.264's yuv420p halves both)");
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    throw InputError("--size " + text + ": the width and height must be 16 to 8192 pixels");
}

// ---------------------------------------------------------------------------------------
// The encoder.

std::string VideoEncoder::find_ffmpeg() {
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  std::size_t start = 0;
  while (start <= dirs.size()) {
    const std::size_t end = std::min(dirs.find(':', start), dirs.size());
    const std::string dir = end > start ? dirs.substr(start, end - start) : ".";
    const fs::path candidate = fs::path(dir) / "ffmpeg";
    std::error_code ec;
    if (fs::is_regular_file(candidate, ec) && access(candidate.c_str(), X_OK) == 0) return candidate.string();
    start = end + 1;
  }
  throw InputError("ffmpeg was not found on the PATH; dragsim movie encodes its frames with it: install Debian's "
                   "ffmpeg (apt-get install ffmpeg)");
}

VideoEncoder::VideoEncoder(const std::string& out, int width, int height, double fps)
    : out_(out), width_(width), height_(height) {
  const std::string ffmpeg = find_ffmpeg();
  const fs::path target(out);
  const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  fs::create_directories(folder);
  // Hidden, in the same folder (so the rename is atomic), and one per process.
  temporary_ = (folder / ("." + target.filename().string() + ".partial." + std::to_string(getpid()))).string();
  log_ = temporary_ + ".log";
  char rate[32];
  std::snprintf(rate, sizeof rate, "%.6g", fps);
  const std::vector<std::string> argv = {
      ffmpeg, "-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
      std::to_string(width) + "x" + std::to_string(height), "-framerate", rate, "-i", "pipe:0", "-an", "-c:v",
      "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4",
      temporary_};
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) throw RunFailure(std::string("cannot make a pipe to ffmpeg: ") + std::strerror(errno));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[0], STDIN_FILENO);  // dup2 clears close-on-exec
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int started = posix_spawn(&pid, ffmpeg.c_str(), &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(fds[0]);
  if (started != 0) {
    close(fds[1]);
    std::error_code ec;
    fs::remove(log_, ec);
    throw RunFailure("cannot start " + ffmpeg + ": " + std::strerror(started));
  }
  pid_ = pid;
  pipe_ = fds[1];
  // A dead ffmpeg must give EPIPE (and its message), not kill dragsim with SIGPIPE.
  old_sigpipe_ = std::signal(SIGPIPE, SIG_IGN);
}

VideoEncoder::~VideoEncoder() {
  if (!finished_) abandon();
  std::signal(SIGPIPE, old_sigpipe_ == SIG_ERR ? SIG_DFL : old_sigpipe_);
}

void VideoEncoder::abandon() {
  if (pipe_ >= 0) close(pipe_);
  pipe_ = -1;
  if (pid_ > 0) {
    kill(static_cast<pid_t>(pid_), SIGTERM);
    int status = 0;
    while (waitpid(static_cast<pid_t>(pid_), &status, 0) < 0 && errno == EINTR) {
    }
  }
  pid_ = -1;
  std::error_code ec;
  fs::remove(temporary_, ec);
  fs::remove(log_, ec);
  finished_ = true;
}

void VideoEncoder::fail(const std::string& given) {
  std::string what = given;
  if (pipe_ >= 0) close(pipe_);
  pipe_ = -1;
  if (pid_ > 0) {  // let it finish its complaint (its input is closed now), and say how it ended
    int status = 0;
    while (waitpid(static_cast<pid_t>(pid_), &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    if (WIFSIGNALED(status)) what += ", killed by signal " + std::to_string(WTERMSIG(status));
    if (WIFEXITED(status) && WEXITSTATUS(status) != 0) what += ", exit status " + std::to_string(WEXITSTATUS(status));
  }
  std::ifstream in(log_);
  std::string said((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!said.empty() && std::isspace(static_cast<unsigned char>(said.back()))) said.pop_back();
  if (said.size() > 2000) said = "..." + said.substr(said.size() - 2000);
  abandon();
  throw RunFailure("ffmpeg " + what + (said.empty() ? std::string(" (it said nothing)") : ": " + said) + "; " + out_ +
                   " was not written");
}

void VideoEncoder::write(const Image& frame) {
  if (frame.width() != width_ || frame.height() != height_) throw std::logic_error("a frame of the wrong size");
  const std::uint8_t* p = frame.data();
  std::size_t left = frame.bytes();
  while (left > 0) {
    const ssize_t n = ::write(pipe_, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) fail(std::string("stopped reading its frames (") + std::strerror(errno) + ")");
    p += n;
    left -= static_cast<std::size_t>(n);
  }
}

void VideoEncoder::finish() {
  close(pipe_);
  pipe_ = -1;
  int status = 0;
  while (waitpid(static_cast<pid_t>(pid_), &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  if (!WIFEXITED(status)) fail("was killed by signal " + std::to_string(WTERMSIG(status)));
  if (WEXITSTATUS(status) != 0) fail("failed with exit status " + std::to_string(WEXITSTATUS(status)));
  // Durable, then renamed, then the folder's entry durable (as write_file_atomically).
  const int fd = open(temporary_.c_str(), O_RDONLY);
  if (fd < 0 || fsync(fd) != 0) {
    if (fd >= 0) close(fd);
    fail("wrote no readable file");
  }
  close(fd);
  if (std::rename(temporary_.c_str(), out_.c_str()) != 0)
    fail(std::string("finished, but the file could not be renamed to its name (") + std::strerror(errno) + ")");
  const fs::path folder = fs::path(out_).parent_path().empty() ? fs::path(".") : fs::path(out_).parent_path();
  const int dir = open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (dir >= 0) {
    fsync(dir);
    close(dir);
  }
  std::error_code ec;
  fs::remove(log_, ec);
  finished_ = true;
}

// ---------------------------------------------------------------------------------------
// The observer and the command.

MovieObserver::MovieObserver(const MovieOptions& options, MovieColor color, int width, int height)
    : o_(options), steps_{options.from, options.to, options.every}, image_(width, height) {
  style_.color = color;
  total_ = options.to >= options.from ? (options.to - options.from) / options.every + 1 : 0;
  progress_ = ProgressLine("movie: frames", total_);
}

void MovieObserver::observe(const std::string& dir, const Simulation& sim) {
  (void)dir;
  const FrameState frame = frame_state(sim, style_.color == MovieColor::force);
  if (frames_ == 0 && style_.color == MovieColor::speed) style_.speed_max = speed_scale(frame);
  render_frame(frame, style_, image_);
  if (!encoder_) encoder_ = std::make_unique<VideoEncoder>(o_.out, image_.width(), image_.height(), o_.fps);
  encoder_->write(image_);
  ++frames_;
  progress_.update(frames_, "step " + std::to_string(sim.step_count()));
  if (frames_ == total_) progress_.finish();
}

void MovieObserver::finish() {
  if (!encoder_) throw InputError("the window held no frame");
  encoder_->finish();
}

int movie_command(const MovieOptions& given) {
  MovieOptions o = given;
  MovieColor color;
  if (o.color == "speed")
    color = MovieColor::speed;
  else if (o.color == "force")
    color = MovieColor::force;
  else
    throw InputError("--color must be speed (|v - V_tracer|) or force (force chains), not '" + o.color + "'");
  int width = 0, height = 0;
  parse_frame_size(o.size, width, height);
  if (!(o.fps > 0.0 && o.fps <= 240.0)) throw InputError("--fps must be above 0 and at most 240 (got " + format("%g", o.fps) + ")");
  if (o.every < 1) throw InputError("--every must be at least 1");
  if (o.out.empty())
    o.out = (fs::path(o.dir) / "movie" / ("movie_" + std::to_string(o.from) + "_" + std::to_string(o.to) + ".mp4")).string();
  std::string ext = fs::path(o.out).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext != ".mp4") throw InputError("--out must name an .mp4 file (got '" + o.out + "')");
  (void)VideoEncoder::find_ffmpeg();  // before the replay, not after it
  MovieObserver movie(o, color, width, height);
  replay_pass({o.dir}, o.from, o.to, o.threads, {&movie});
  movie.finish();
  const FrameStyle& st = movie.style();
  std::printf("movie of %ld frames (%dx%d, %g fps, colour by %s, scale 0 to %.3g %s) written to %s\n", movie.frames(),
              width, height, o.fps, o.color.c_str(), color == MovieColor::speed ? st.speed_max : st.load_max,
              color == MovieColor::speed ? "d/tau" : "<|f_n|>", o.out.c_str());
  return 0;
}

}  // namespace dragsim
