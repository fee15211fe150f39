// The RGB canvas and PNG writing; see image.h.
#include "data/image.h"

#include <gif_lib.h>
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

namespace {

// The GIF palette: the 6 x 6 x 6 colour cube (216 entries) and 40 greys; a pixel takes its nearest entry.
std::vector<GifColorType> gif_palette() {
  std::vector<GifColorType> p;
  for (int r = 0; r < 6; ++r)
    for (int g = 0; g < 6; ++g)
      for (int b = 0; b < 6; ++b) p.push_back({uint8_t(51 * r), uint8_t(51 * g), uint8_t(51 * b)});
  for (int k = 0; k < 40; ++k) {
    const uint8_t v = uint8_t(std::lround(255.0 * (k + 1) / 41.0));
    p.push_back({v, v, v});
  }
  return p;
}

uint8_t palette_index(Rgb c) {
  const int r = (c[0] + 25) / 51, g = (c[1] + 25) / 51, b = (c[2] + 25) / 51;
  const int cube = 36 * r + 6 * g + b;
  const int lo = std::min({c[0], c[1], c[2]}), hi = std::max({c[0], c[1], c[2]});
  if (hi - lo > 12) return uint8_t(cube);
  // Near-grey: the grey ramp unless the cube's own grey is as close.
  const int mean = (c[0] + c[1] + c[2]) / 3;
  const int k = std::clamp(int(std::lround(mean * 41.0 / 255.0)) - 1, 0, 39);
  const int grey = int(std::lround(255.0 * (k + 1) / 41.0)), cube_grey = 51 * ((mean + 25) / 51);
  return std::abs(grey - mean) < std::abs(cube_grey - mean) ? uint8_t(216 + k) : uint8_t(cube);
}

int append_bytes(GifFileType* gif, const GifByteType* bytes, int n) {
  static_cast<std::string*>(gif->UserData)->append(reinterpret_cast<const char*>(bytes), size_t(n));
  return n;
}

}  // namespace

void write_gif(const std::string& path, const std::vector<Image>& frames, int delay_cs) {
  PNP_CHECK(!frames.empty(), "write_gif: no frames for ", path);
  const int w = frames[0].width(), h = frames[0].height();
  for (const Image& f : frames) PNP_CHECK(f.width() == w && f.height() == h, "write_gif: frames of different sizes for ", path);
  std::string bytes;
  int error = 0;
  GifFileType* gif = EGifOpen(&bytes, append_bytes, &error);
  PNP_CHECK(gif, "write_gif: giflib cannot start ", path, ": ", GifErrorString(error));
  std::vector<GifColorType> palette = gif_palette();
  palette.resize(256, GifColorType{0, 0, 0});
  ColorMapObject* map = GifMakeMapObject(256, palette.data());
  bool ok = map && EGifPutScreenDesc(gif, w, h, 8, 0, map) == GIF_OK;
  // Loop forever (the NETSCAPE2.0 application extension).
  const unsigned char loop[3] = {1, 0, 0};
  ok = ok && EGifPutExtensionLeader(gif, APPLICATION_EXT_FUNC_CODE) == GIF_OK && EGifPutExtensionBlock(gif, 11, "NETSCAPE2.0") == GIF_OK &&
       EGifPutExtensionBlock(gif, 3, loop) == GIF_OK && EGifPutExtensionTrailer(gif) == GIF_OK;
  std::vector<GifPixelType> row(static_cast<size_t>(w));
  for (const Image& f : frames) {
    GraphicsControlBlock control{DISPOSAL_UNSPECIFIED, false, delay_cs, NO_TRANSPARENT_COLOR};
    GifByteType extension[4];
    EGifGCBToExtension(&control, extension);
    ok = ok && EGifPutExtension(gif, GRAPHICS_EXT_FUNC_CODE, 4, extension) == GIF_OK;
    ok = ok && EGifPutImageDesc(gif, 0, 0, w, h, false, nullptr) == GIF_OK;
    for (int y = 0; ok && y < h; ++y) {
      for (int x = 0; x < w; ++x) row[size_t(x)] = palette_index(f.get(x, y));
      ok = EGifPutLine(gif, row.data(), w) == GIF_OK;
    }
  }
  const int put_error = gif->Error;
  const bool closed = EGifCloseFile(gif, &error) == GIF_OK;
  GifFreeMapObject(map);
  PNP_CHECK(ok && closed, "write_gif: giflib failed on ", path, ": ", GifErrorString(ok ? error : put_error));
  write_file_atomic(path, bytes);
}

}  // namespace pnp
