// Line plots; see plot.h.
#include "train/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace pnp {

void plot_lines(const std::string& path, const std::string& title, const std::string& x_label, const std::vector<PlotSeries>& series,
                bool log_y, int width, int height) {
  Image img(width, height, {255, 255, 255});
  const int left = 70, right = width - 20, top = 40, bottom = height - 50;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  auto ty = [&](double y) { return log_y ? std::log10(y) : y; };
  for (const PlotSeries& s : series)
    for (auto [x, y] : s.points) {
      if (log_y && !(y > 0)) continue;
      if (!std::isfinite(y)) continue;
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, ty(y)), y1 = std::max(y1, ty(y));
    }
  if (!(x1 > x0)) x1 = x0 + 1;
  if (!(y1 > y0)) y1 = y0 + 1;
  if (log_y) y0 = std::floor(y0), y1 = std::ceil(y1);
  auto px = [&](double x) { return left + (x - x0) / (x1 - x0) * (right - left); };
  auto py = [&](double y) { return bottom - (ty(y) - y0) / (y1 - y0) * (bottom - top); };
  const Rgb axis{60, 60, 60}, grid{225, 225, 225};
  // Grid and ticks.
  char buf[64];
  for (int k = 0; k <= 5; ++k) {
    const double x = x0 + (x1 - x0) * k / 5;
    img.line(px(x), top, px(x), bottom, grid);
    std::snprintf(buf, sizeof buf, "%.0f", x);
    img.text(px(x) - 10, bottom + 8, buf, axis, 1);
  }
  const int y_ticks = log_y ? int(y1 - y0) : 5;
  for (int k = 0; k <= y_ticks; ++k) {
    const double v = y0 + (y1 - y0) * k / std::max(1, y_ticks);
    const double y = log_y ? std::pow(10.0, v) : v;
    img.line(left, py(y), right, py(y), grid);
    std::snprintf(buf, sizeof buf, log_y ? "%g" : "%.3g", y);
    img.text(8, py(y) - 4, buf, axis, 1);
  }
  img.line(left, bottom, right, bottom, axis);
  img.line(left, top, left, bottom, axis);
  img.text(left, 12, title, {0, 0, 0}, 2);
  img.text((left + right) / 2 - 20, bottom + 28, x_label, axis, 1);
  int legend_y = top + 8;
  for (const PlotSeries& s : series) {
    bool have = false;
    double lx = 0, ly = 0;
    for (auto [x, y] : s.points) {
      if ((log_y && !(y > 0)) || !std::isfinite(y)) continue;
      if (have) img.line(lx, ly, px(x), py(y), s.colour, 2);
      lx = px(x), ly = py(y), have = true;
    }
    img.fill_rect(right - 170, legend_y, right - 155, legend_y + 8, s.colour);
    img.text(right - 150, legend_y, s.name, {0, 0, 0}, 1);
    legend_y += 14;
  }
  img.save_png(path);
}

}  // namespace pnp
