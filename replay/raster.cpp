#include "replay/raster.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace dragsim {

namespace {

// The glyphs the labels use, 5 columns x 7 rows, '#' set, row by row from the top (each
// row's five characters run together: ".###." then "#...#" ...).
struct Glyph {
  char c;
  const char* rows;  // 35 characters
};
constexpr Glyph kFont[] = {
    {'0', ".###.#...##..###.#.###..##...#.###."}, {'1', "..#...##....#....#....#....#...###."},
    {'2', ".###.#...#....#...#...#...#...#####"}, {'3', "#####...#...#.....#.....##...#.###."},
    {'4', "...#...##..#.#.#..#.#####...#....#."}, {'5', "######....####.....#....##...#.###."},
    {'6', "..##..#...#....####.#...##...#.###."}, {'7', "#####....#...#...#...#....#....#..."},
    {'8', ".###.#...##...#.###.#...##...#.###."}, {'9', ".###.#...##...#.####....#...#..##.."},
    {'.', "..........................##...##.."}, {',', ".....................##....#...#..."},
    {'-', "...............#####..............."}, {'+', ".......#....#..#####..#....#......."},
    {'=', "..........#####.....#####.........."}, {'/', ".........#...#...#...#...#........."},
    {'|', "..#....#....#....#....#....#....#.."}, {'<', "...#...#...#...#.....#.....#.....#."},
    {'>', ".#.....#.....#.....#...#...#...#..."}, {':', "......##...##........##...##......."},
    {'(', "...#...#...#....#....#.....#.....#."}, {')', ".#.....#.....#....#....#...#...#..."},
    {' ', "..................................."}, {'a', "...........###.....#.#####...#.####"},
    {'b', "#....#....#.##.##..##...##...#####."}, {'c', "...........###.#....#....#...#.###."},
    {'d', "....#....#.##.##..###...##...#.####"}, {'e', "...........###.#...#######.....###."},
    {'f', "..##..#..#.#...###...#....#....#..."}, {'g', "......#####...##...#.####....#.###."},
    {'h', "#....#....#.##.##..##...##...##...#"}, {'i', "..#........##....#....#....#...###."},
    {'j', "...#........##....#....#.#..#..##.."}, {'k', "#....#....#..#.#.#..##...#.#..#..#."},
    {'l', ".##....#....#....#....#....#...###."}, {'m', "..........##.#.#.#.##.#.##...##...#"},
    {'n', "..........#.##.##..##...##...##...#"}, {'o', "...........###.#...##...##...#.###."},
    {'p', "..........####.#...#####.#....#...."}, {'q', "...........##.##..##.####....#....#"},
    {'r', "..........#.##.##..##....#....#...."}, {'s', "...........###.#.....###.....#####."},
    {'t', ".#....#...###...#....#....#..#..##."}, {'u', "..........#...##...##...##..##.##.#"},
    {'v', "..........#...##...##...#.#.#...#.."}, {'w', "..........#...##...##.#.##.#.#.#.#."},
    {'x', "..........#...#.#.#...#...#.#.#...#"}, {'y', "..........#...##...#.####....#.###."},
    {'z', "..........#####...#...#...#...#####"}, {'V', "#...##...##...##...##...#.#.#...#.."},
    {'F', "######....#....####.#....#....#...."},
};

const char* glyph_rows(char c) {
  for (const Glyph& g : kFont)
    if (g.c == c) return g.rows;
  return nullptr;
}

constexpr std::uint8_t kViridis[33][3] = {
    {68, 1, 84},     {71, 13, 96},    {72, 24, 106},   {72, 35, 116},   {71, 45, 123},   {69, 55, 129},
    {66, 64, 134},   {62, 73, 137},   {59, 82, 139},   {55, 91, 141},   {51, 99, 141},   {47, 107, 142},
    {44, 114, 142},  {41, 122, 142},  {38, 130, 142},  {35, 137, 142},  {33, 145, 140},  {31, 152, 139},
    {31, 160, 136},  {34, 167, 133},  {40, 174, 128},  {50, 182, 122},  {63, 188, 115},  {78, 195, 107},
    {94, 201, 98},   {112, 207, 87},  {132, 212, 75},  {152, 216, 62},  {173, 220, 48},  {194, 223, 35},
    {216, 226, 25},  {236, 229, 27},  {253, 231, 37}};

// The pixels whose centres lie in [lo, hi]: indices ceil(lo - 1/2) .. floor(hi - 1/2).
int first_centre(double lo) { return static_cast<int>(std::ceil(lo - 0.5)); }
int last_centre(double hi) { return static_cast<int>(std::floor(hi - 0.5)); }

}  // namespace

Image::Image(int width, int height, Rgb background) : width_(width), height_(height) {
  if (width < 1 || height < 1) throw std::invalid_argument("an image needs a positive size");
  pixels_.resize(static_cast<std::size_t>(width) * height * 3);
  clear_clip();
  fill(background);
}

Rgb Image::at(int i, int j) const {
  if (i < 0 || j < 0 || i >= width_ || j >= height_) throw std::out_of_range("pixel outside the image");
  const std::uint8_t* p = &pixels_[(static_cast<std::size_t>(j) * width_ + i) * 3];
  return {p[0], p[1], p[2]};
}

void Image::set_clip(int i0, int j0, int i1, int j1) {
  clip_i0_ = std::clamp(i0, 0, width_);
  clip_j0_ = std::clamp(j0, 0, height_);
  clip_i1_ = std::clamp(i1, clip_i0_, width_);
  clip_j1_ = std::clamp(j1, clip_j0_, height_);
}

void Image::span(int j, int i0, int i1, Rgb c) {
  if (j < clip_j0_ || j >= clip_j1_) return;
  i0 = std::max(i0, clip_i0_);
  i1 = std::min(i1, clip_i1_ - 1);
  if (i0 > i1) return;
  std::uint8_t* p = &pixels_[(static_cast<std::size_t>(j) * width_ + i0) * 3];
  for (int i = i0; i <= i1; ++i, p += 3) p[0] = c.r, p[1] = c.g, p[2] = c.b;
}

void Image::fill(Rgb c) {
  for (int j = clip_j0_; j < clip_j1_; ++j) span(j, clip_i0_, clip_i1_ - 1, c);
}

void Image::fill_rect(double x0, double y0, double x1, double y1, Rgb c) {
  // Half-open: centres in [x0, x1) are those at indices ceil(x0 - 1/2) .. ceil(x1 - 1/2) - 1.
  const int i0 = first_centre(x0), i1 = first_centre(x1) - 1;
  for (int j = std::max(first_centre(y0), clip_j0_); j <= std::min(first_centre(y1) - 1, clip_j1_ - 1); ++j)
    span(j, i0, i1, c);
}

void Image::fill_disk(double cx, double cy, double r, Rgb c) {
  if (!(r > 0.0)) return;
  const int j0 = std::max(first_centre(cy - r), clip_j0_), j1 = std::min(last_centre(cy + r), clip_j1_ - 1);
  for (int j = j0; j <= j1; ++j) {
    const double dy = j + 0.5 - cy, half2 = r * r - dy * dy;
    if (half2 < 0.0) continue;
    const double half = std::sqrt(half2);
    span(j, first_centre(cx - half), last_centre(cx + half), c);
  }
}

void Image::fill_ring(double cx, double cy, double r_outer, double r_inner, Rgb c) {
  if (!(r_outer > 0.0)) return;
  r_inner = std::max(r_inner, 0.0);
  const int j0 = std::max(first_centre(cy - r_outer), clip_j0_);
  const int j1 = std::min(last_centre(cy + r_outer), clip_j1_ - 1);
  for (int j = j0; j <= j1; ++j) {
    const double dy = j + 0.5 - cy, outer2 = r_outer * r_outer - dy * dy;
    if (outer2 < 0.0) continue;
    const double outer = std::sqrt(outer2), inner2 = r_inner * r_inner - dy * dy;
    if (inner2 < 0.0) {
      span(j, first_centre(cx - outer), last_centre(cx + outer), c);
      continue;
    }
    // Two spans: r_inner < |x - cx| <= r_outer, the inner bound strict.
    const double inner = std::sqrt(inner2);
    int a = first_centre(cx - outer), b = last_centre(cx - inner);
    if (b + 0.5 == cx - inner) --b;
    span(j, a, b, c);
    a = first_centre(cx + inner);
    if (a + 0.5 == cx + inner) ++a;
    span(j, a, last_centre(cx + outer), c);
  }
}

void Image::fill_segment(double x0, double y0, double x1, double y1, double width, Rgb c) {
  const double h = 0.5 * width;
  if (!(h > 0.0)) return;
  const double ex = x1 - x0, ey = y1 - y0, len2 = ex * ex + ey * ey;
  const int i0 = std::max(first_centre(std::min(x0, x1) - h), clip_i0_);
  const int i1 = std::min(last_centre(std::max(x0, x1) + h), clip_i1_ - 1);
  const int j0 = std::max(first_centre(std::min(y0, y1) - h), clip_j0_);
  const int j1 = std::min(last_centre(std::max(y0, y1) + h), clip_j1_ - 1);
  for (int j = j0; j <= j1; ++j) {
    const double py = j + 0.5 - y0;
    for (int i = i0; i <= i1; ++i) {
      const double px = i + 0.5 - x0;
      const double t = len2 > 0.0 ? std::clamp((px * ex + py * ey) / len2, 0.0, 1.0) : 0.0;
      const double dx = px - t * ex, dy = py - t * ey;
      if (dx * dx + dy * dy <= h * h) {
        std::uint8_t* p = &pixels_[(static_cast<std::size_t>(j) * width_ + i) * 3];
        p[0] = c.r, p[1] = c.g, p[2] = c.b;
      }
    }
  }
}

int Image::draw_text(int i, int j, const std::string& text, int scale, Rgb c) {
  scale = std::max(scale, 1);
  int x = i;
  for (char ch : text) {
    const char* rows = glyph_rows(ch);
    for (int row = 0; row < 7; ++row)
      for (int col = 0; col < 5; ++col) {
        const bool on = rows ? rows[row * 5 + col] == '#' : (row == 0 || row == 6 || col == 0 || col == 4);
        if (on) fill_rect(x + col * scale, j + row * scale, x + (col + 1) * scale, j + (row + 1) * scale, c);
      }
    x += 6 * scale;
  }
  return x - i;
}

Rgb viridis(double t) {
  if (std::isnan(t)) return {128, 128, 128};
  const double u = std::clamp(t, 0.0, 1.0) * 32.0;
  const int k = std::min(static_cast<int>(u), 31);
  const double w = u - k;
  auto mix = [&](int ch) {
    return static_cast<std::uint8_t>(std::lround((1.0 - w) * kViridis[k][ch] + w * kViridis[k + 1][ch]));
  };
  return {mix(0), mix(1), mix(2)};
}

}  // namespace dragsim
