// A small RGB canvas for the pictures the tools write (BEV renders, later loss curves): points,
// lines, filled rectangles and text (stb_easy_font), saved as PNG with stb_image_write, and
// animated GIFs of several (giflib). Also the
// writer of single-channel PNGs (the synthetic world's map masks).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace pnp {

using Rgb = std::array<uint8_t, 3>;

class Image {
 public:
  Image(int width, int height, Rgb background = {0, 0, 0});
  int width() const { return width_; }
  int height() const { return height_; }
  void set(int x, int y, Rgb c);  // ignores pixels outside the image
  Rgb get(int x, int y) const;
  void line(double x0, double y0, double x1, double y1, Rgb c, int thickness = 1);
  void fill_rect(int x0, int y0, int x1, int y1, Rgb c);
  // Text with its top-left corner at (x, y), scale = pixels per font unit (stb_easy_font is ~7 units tall).
  void text(double x, double y, const std::string& s, Rgb c, int scale = 1);
  void save_png(const std::string& path) const;  // throws naming the path on failure

 private:
  int width_, height_;
  std::vector<uint8_t> pixels_;  // [height, width, 3]
};

// An animated GIF of equally sized frames, looping, `delay_cs` hundredths of a second a frame
// (giflib; a fixed 256-colour palette: the 6 x 6 x 6 cube and 40 greys). Written atomically.
void write_gif(const std::string& path, const std::vector<Image>& frames, int delay_cs = 10);

// Writes a row-major [rows, cols] 8-bit grey image.
void write_gray_png(const std::string& path, const std::vector<uint8_t>& pixels, int rows, int cols);

}  // namespace pnp
