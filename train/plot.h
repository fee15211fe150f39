// Line plots as PNG (loss curves): series of (x, y) points on shared axes with tick labels and a
// legend, drawn on data/image.h's canvas.
#pragma once

#include <string>
#include <vector>

#include "data/image.h"

namespace pnp {

struct PlotSeries {
  std::string name;
  Rgb colour;
  std::vector<std::pair<double, double>> points;
};

// log_y: logarithmic y axis (non-positive values are skipped).
void plot_lines(const std::string& path, const std::string& title, const std::string& x_label, const std::vector<PlotSeries>& series,
                bool log_y = true, int width = 900, int height = 520);

}  // namespace pnp
