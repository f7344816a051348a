// A small rasteriser for movie frames: an RGB24 image, filled disks, rings and thick
// segments, a 5x7 bitmap font and the viridis colour map. Pixel (i, j) is the square
// [i, i+1) x [j, j+1), j downward; a shape paints a pixel when the pixel's centre lies in it
// (no anti-aliasing, so what a shape covers is an exact lattice count that tests can check).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace dragsim {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb& o) const { return r == o.r && g == o.g && b == o.b; }
  bool operator!=(const Rgb& o) const { return !(*this == o); }
};

class Image {
 public:
  Image(int width, int height, Rgb background = {255, 255, 255});
  int width() const { return width_; }
  int height() const { return height_; }
  // Row-major RGB24, top row first: what ffmpeg's rawvideo rgb24 reads.
  const std::uint8_t* data() const { return pixels_.data(); }
  std::size_t bytes() const { return pixels_.size(); }
  Rgb at(int i, int j) const;

  // Painting is limited to the pixels [i0, i1) x [j0, j1) (and always to the image).
  void set_clip(int i0, int j0, int i1, int j1);
  void clear_clip() { set_clip(0, 0, width_, height_); }

  void fill(Rgb c);
  void fill_rect(double x0, double y0, double x1, double y1, Rgb c);  // centres in [x0,x1) x [y0,y1)
  void fill_disk(double cx, double cy, double r, Rgb c);              // centres within r
  void fill_ring(double cx, double cy, double r_outer, double r_inner, Rgb c);  // r_inner < d <= r_outer
  // A segment of this width with round ends: centres within width/2 of it.
  void fill_segment(double x0, double y0, double x1, double y1, double width, Rgb c);

  // Text in the 5x7 font, each glyph 6 x 8 cells of `scale` pixels, top-left at (i, j).
  // Characters the font lacks are drawn as hollow boxes. Returns the width drawn.
  int draw_text(int i, int j, const std::string& text, int scale, Rgb c);
  static int text_width(const std::string& text, int scale) { return static_cast<int>(text.size()) * 6 * scale; }

 private:
  void span(int j, int i0, int i1, Rgb c);  // pixels [i0, i1] of row j, clipped
  int width_, height_;
  int clip_i0_ = 0, clip_j0_ = 0, clip_i1_ = 0, clip_j1_ = 0;
  std::vector<std::uint8_t> pixels_;
};

// matplotlib's viridis (perceptually uniform, dark purple at 0 to yellow at 1), linear
// between 33 samples of its table; t is clamped to [0, 1], NaN gives grey.
Rgb viridis(double t);

}  // namespace dragsim
