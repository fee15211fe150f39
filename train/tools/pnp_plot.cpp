// pnp_plot: a PNG line plot from a JSON spec (scripts/make_report.py draws the report's figures
// with it; train/plot.h draws).
//   pnp_plot --spec FIG.json --out FIG.png
//   FIG.json: {"title": "...", "x_label": "...", "log_y": false,
//              "series": [{"name": "...", "colour": [r, g, b], "points": [[x, y], ...]}, ...]}
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "autograd/error.h"
#include "train/plot.h"

namespace {

pnp::PlotSeries series_of(const nlohmann::json& s, const std::string& where) {
  PNP_CHECK(s.is_object() && s.contains("name") && s.contains("points"), where, ": a series is {\"name\": ..., \"points\": [[x, y], ...]}");
  pnp::PlotSeries out;
  out.name = s["name"].get<std::string>();
  const nlohmann::json colour = s.value("colour", nlohmann::json::array({40, 110, 220}));
  PNP_CHECK(colour.is_array() && colour.size() == 3, where, ": 'colour' of series '", out.name, "' must be [r, g, b]");
  out.colour = {uint8_t(colour[0].get<int>()), uint8_t(colour[1].get<int>()), uint8_t(colour[2].get<int>())};
  for (const auto& p : s["points"]) {
    PNP_CHECK(p.is_array() && p.size() == 2 && p[0].is_number() && p[1].is_number(), where, ": series '", out.name,
              "' has a point that is not [x, y]: ", p.dump());
    out.points.push_back({p[0].get<double>(), p[1].get<double>()});
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pnp_plot: a PNG line plot from a JSON spec"};
  std::string spec_path, out_path;
  app.add_option("--spec", spec_path, "the plot as JSON: title, x_label, log_y, series")->required();
  app.add_option("--out", out_path, "the PNG to write")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    std::ifstream in(spec_path);
    PNP_CHECK(in.good(), "pnp_plot: cannot read ", spec_path);
    nlohmann::json spec;
    try {
      spec = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw pnp::Error(spec_path + ": not JSON (" + e.what() + ")");
    }
    PNP_CHECK(spec.is_object() && spec.contains("series") && spec["series"].is_array(), spec_path,
              ": a plot spec is {\"title\", \"x_label\", \"log_y\", \"series\": [...]}");
    std::vector<pnp::PlotSeries> series;
    for (const auto& s : spec["series"]) series.push_back(series_of(s, spec_path));
    pnp::plot_lines(out_path, spec.value("title", ""), spec.value("x_label", ""), series, spec.value("log_y", false));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_plot: %s\n", e.what());
    return 1;
  }
  return 0;
}
