// Bird's-eye-view pictures of the online tracker; see track_render.h.
#include "train/track_render.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <set>

namespace pnp {

namespace {

const std::vector<std::array<double, 2>> kNoTrail;

// Distinct colours for track ids (id modulo 10).
Rgb track_colour(int64_t id) {
  static const Rgb colours[] = {{255, 99, 71},  {65, 180, 255}, {255, 200, 40},  {90, 220, 120}, {220, 110, 255},
                                {255, 150, 40}, {40, 220, 210}, {255, 120, 180}, {170, 210, 60}, {150, 150, 255}};
  return colours[size_t(id % 10)];
}

void draw_box(Image& image, const std::function<std::array<double, 2>(double, double)>& to_px, double x, double y, double width,
              double length, double yaw, Rgb colour, int thickness) {
  const double c = std::cos(yaw), s = std::sin(yaw), hl = length / 2, hw = width / 2;
  const double local[4][2] = {{hl, hw}, {hl, -hw}, {-hl, -hw}, {-hl, hw}};
  std::array<std::array<double, 2>, 4> corners;
  for (int k = 0; k < 4; ++k) corners[size_t(k)] = to_px(x + c * local[k][0] - s * local[k][1], y + s * local[k][0] + c * local[k][1]);
  for (int k = 0; k < 4; ++k)
    image.line(corners[size_t(k)][0], corners[size_t(k)][1], corners[size_t((k + 1) % 4)][0], corners[size_t((k + 1) % 4)][1], colour,
               thickness);
  const auto centre = to_px(x, y), front = to_px(x + c * hl, y + s * hl);
  image.line(centre[0], centre[1], front[0], front[1], colour, thickness);  // heading
}

}  // namespace

void TrackHistory::add(const std::vector<TrackReport>& tracks) {
  std::set<int64_t> alive;
  for (const TrackReport& t : tracks) {
    alive.insert(t.id);
    auto& trail = trails_[t.id];
    trail.push_back({t.box_world.x, t.box_world.y});
    if (trail.size() > keep_) trail.erase(trail.begin());
  }
  for (auto it = trails_.begin(); it != trails_.end();) it = alive.count(it->first) ? std::next(it) : trails_.erase(it);
}

const std::vector<std::array<double, 2>>& TrackHistory::trail(int64_t id) const {
  const auto it = trails_.find(id);
  return it == trails_.end() ? kNoTrail : it->second;
}

Image render_tracking_frame(const Tensor<float>& points, const std::vector<BoxLabel>& labels, const std::vector<TrackReport>& tracks,
                            const TrackHistory& history, const Pose2& to_ego, const std::string& title, const RenderOptions& options) {
  const int pixels = options.pixels;
  Image image(pixels, pixels, {12, 12, 16});
  const double scale = pixels / (2 * options.range_m);
  const std::function<std::array<double, 2>(double, double)> to_px = [&](double x, double y) {
    return std::array<double, 2>{pixels / 2.0 - y * scale, pixels / 2.0 - x * scale};
  };
  const int64_t stride = points.dim() == 2 ? points.size(1) : 3;
  for (int64_t i = 0; i < points.size(0); ++i) {  // points first: ground dim, the rest light grey
    const float* p = points.data() + i * stride;
    const auto px = to_px(p[0], p[1]);
    image.set(int(px[0]), int(px[1]), p[2] < 0.3f ? Rgb{45, 45, 50} : Rgb{150, 150, 160});
  }
  for (const BoxLabel& b : labels)
    if (b.class_index >= 0) draw_box(image, to_px, b.x, b.y, b.width, b.length, b.yaw, {110, 110, 110}, 1);
  for (const TrackReport& t : tracks) {
    const Rgb colour = track_colour(t.id);
    const auto& trail = history.trail(t.id);
    for (size_t k = 1; k < trail.size(); ++k) {
      const auto a = to_ego.apply(trail[k - 1][0], trail[k - 1][1]), b = to_ego.apply(trail[k][0], trail[k][1]);
      const auto pa = to_px(a[0], a[1]), pb = to_px(b[0], b[1]);
      image.line(pa[0], pa[1], pb[0], pb[1], colour, 1);
    }
    std::array<double, 2> from{t.box_ego.x, t.box_ego.y};
    for (const auto& f : t.forecast_ego) {  // the forecast: a thin line through dots every step
      const auto pa = to_px(from[0], from[1]), pb = to_px(f[0], f[1]);
      image.line(pa[0], pa[1], pb[0], pb[1], colour, 1);
      image.fill_rect(int(pb[0]) - 1, int(pb[1]) - 1, int(pb[0]) + 2, int(pb[1]) + 2, colour);
      from = f;
    }
    draw_box(image, to_px, t.box_ego.x, t.box_ego.y, t.box_ego.width, t.box_ego.length, t.box_ego.yaw, colour, t.from_sot ? 1 : 2);
    char label[32];
    std::snprintf(label, sizeof label, "%lld %.2f", (long long)t.id, t.score);
    const auto centre = to_px(t.box_ego.x, t.box_ego.y);
    image.text(centre[0] + 5, centre[1] - 5, label, colour, 1);
  }
  const auto ego = to_px(0, 0);
  image.fill_rect(int(ego[0]) - 3, int(ego[1]) - 3, int(ego[0]) + 4, int(ego[1]) + 4, {255, 60, 60});
  image.text(8, 8, title, {230, 230, 230}, 2);
  char legend[200];
  std::snprintf(legend, sizeof legend,
                "tracks: coloured by id (thin box: kept by single-object tracking), trail = last %g s, dots = forecast every %g s; grey "
                "boxes = ground truth; red = ego",
                options.trail_s, options.forecast_step_s);
  image.text(8, pixels - 24, legend, {200, 200, 200}, 1);
  return image;
}

}  // namespace pnp
