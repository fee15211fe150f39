// The RGB canvas and PNG writing; see image.h.
#include "data/image.h"

#include <stb_easy_font.h>
#include <stb_image_write.h>

#include <algorithm>
#include <cmath>

#include "autograd/atomic_file.h"
#include "autograd/error.h"

namespace pnp {

Image::Image(int width, int height, Rgb background) : width_(width), height_(height) {
  PNP_CHECK(width > 0 && height > 0, "Image: size must be positive, got ", width, "x", height);
  pixels_.resize(size_t(width) * size_t(height) * 3);
  for (size_t i = 0; i < pixels_.size(); i += 3) std::copy(background.begin(), background.end(), pixels_.begin() + long(i));
}

void Image::set(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= width_ || y >= height_) return;
  std::copy(c.begin(), c.end(), pixels_.begin() + (long(y) * width_ + x) * 3);
}

Rgb Image::get(int x, int y) const {
  const size_t i = (size_t(y) * size_t(width_) + size_t(x)) * 3;
  return {pixels_[i], pixels_[i + 1], pixels_[i + 2]};
}

void Image::line(double x0, double y0, double x1, double y1, Rgb c, int thickness) {
  const double length = std::max(std::abs(x1 - x0), std::abs(y1 - y0));
  const int steps = int(std::ceil(length)) + 1;
  const int r0 = -(thickness - 1) / 2, r1 = thickness / 2;
  for (int i = 0; i <= steps; ++i) {
    const double s = steps == 0 ? 0 : double(i) / steps;
    const int x = int(std::lround(x0 + s * (x1 - x0))), y = int(std::lround(y0 + s * (y1 - y0)));
    for (int dy = r0; dy <= r1; ++dy)
      for (int dx = r0; dx <= r1; ++dx) set(x + dx, y + dy, c);
  }
}

void Image::fill_rect(int x0, int y0, int x1, int y1, Rgb c) {
  for (int y = std::max(0, y0); y < std::min(height_, y1); ++y)
    for (int x = std::max(0, x0); x < std::min(width_, x1); ++x) set(x, y, c);
}

void Image::text(double x, double y, const std::string& s, Rgb c, int scale) {
  // stb_easy_font emits quads (4 vertices of x, y, z, colour = 16 bytes each) in font units.
  static thread_local std::vector<char> buffer(1 << 16);
  std::string copy = s;
  const int quads = stb_easy_font_print(0, 0, copy.data(), nullptr, buffer.data(), int(buffer.size()));
  const float* v = reinterpret_cast<const float*>(buffer.data());
  for (int q = 0; q < quads; ++q) {
    const float* quad = v + q * 16;
    const float qx0 = quad[0], qy0 = quad[1], qx1 = quad[8], qy1 = quad[9];
    fill_rect(int(std::lround(x + qx0 * scale)), int(std::lround(y + qy0 * scale)), int(std::lround(x + qx1 * scale)),
              int(std::lround(y + qy1 * scale)), c);
  }
}

void Image::save_png(const std::string& path) const {
  AtomicFile file(path);
  PNP_CHECK(stbi_write_png(file.temp_path().c_str(), width_, height_, 3, pixels_.data(), width_ * 3) != 0, "cannot write PNG ", path,
            " (does the folder exist and is it writable?)");
  file.commit();
}

void write_gray_png(const std::string& path, const std::vector<uint8_t>& pixels, int rows, int cols) {
  PNP_CHECK(pixels.size() == size_t(rows) * size_t(cols), "write_gray_png: ", pixels.size(), " pixels for ", rows, "x", cols);
  AtomicFile file(path);
  PNP_CHECK(stbi_write_png(file.temp_path().c_str(), cols, rows, 1, pixels.data(), cols) != 0, "cannot write PNG ", path,
            " (does the folder exist and is it writable?)");
  file.commit();
}

}  // namespace pnp
