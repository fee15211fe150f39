// Rotated-box geometry; see box_geometry.h.
#include "pnpnet/box_geometry.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "autograd/error.h"

namespace pnp {

using Point = std::array<double, 2>;

std::array<Point, 4> box_corners(const BevBox& b) {
  const double c = std::cos(b.yaw), s = std::sin(b.yaw), hl = b.length / 2, hw = b.width / 2;
  const double local[4][2] = {{hl, hw}, {-hl, hw}, {-hl, -hw}, {hl, -hw}};  // counter-clockwise
  std::array<Point, 4> out;
  for (int k = 0; k < 4; ++k) out[size_t(k)] = {b.x + c * local[k][0] - s * local[k][1], b.y + s * local[k][0] + c * local[k][1]};
  return out;
}

double box_area(const BevBox& b) { return std::max(0.0, b.width) * std::max(0.0, b.length); }

bool box_contains(const BevBox& b, double x, double y) {
  // The point in the box's axes: along the heading, then across it.
  const double dx = x - b.x, dy = y - b.y, c = std::cos(b.yaw), s = std::sin(b.yaw);
  return std::abs(c * dx + s * dy) <= 0.5 * b.length && std::abs(-s * dx + c * dy) <= 0.5 * b.width;
}

namespace {

double cross(const Point& o, const Point& a, const Point& b) { return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]); }

double polygon_area(const std::vector<Point>& p) {
  double twice = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const Point& a = p[i];
    const Point& b = p[(i + 1) % p.size()];
    twice += a[0] * b[1] - a[1] * b[0];
  }
  return 0.5 * std::abs(twice);
}

}  // namespace

double intersection_area(const BevBox& a, const BevBox& b) {
  if (box_area(a) <= 0 || box_area(b) <= 0) return 0;
  // Quick reject: circumscribed circles apart.
  const double ra = 0.5 * std::hypot(a.width, a.length), rb = 0.5 * std::hypot(b.width, b.length);
  if (std::hypot(a.x - b.x, a.y - b.y) > ra + rb) return 0;
  // Sutherland-Hodgman: clip a's polygon by each edge of b (both counter-clockwise, convex).
  const std::array<Point, 4> ca = box_corners(a), cb = box_corners(b);
  std::vector<Point> poly(ca.begin(), ca.end()), next;
  poly.reserve(8);
  next.reserve(8);
  for (int e = 0; e < 4 && !poly.empty(); ++e) {
    const Point& p0 = cb[size_t(e)];
    const Point& p1 = cb[size_t((e + 1) % 4)];
    next.clear();
    for (size_t i = 0; i < poly.size(); ++i) {
      const Point& cur = poly[i];
      const Point& prev = poly[(i + poly.size() - 1) % poly.size()];
      const double dc = cross(p0, p1, cur), dp = cross(p0, p1, prev);  // >= 0: inside (left of the edge)
      if (dc >= 0) {
        if (dp < 0) {
          const double t = dp / (dp - dc);
          next.push_back({prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])});
        }
        next.push_back(cur);
      } else if (dp >= 0) {
        const double t = dp / (dp - dc);
        next.push_back({prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])});
      }
    }
    poly.swap(next);
  }
  return poly.size() < 3 ? 0 : polygon_area(poly);
}

double bev_iou(const BevBox& a, const BevBox& b) {
  const double inter = intersection_area(a, b);
  const double uni = box_area(a) + box_area(b) - inter;
  return uni > 0 ? inter / uni : 0;
}

std::vector<int64_t> rotated_nms(const std::vector<BevBox>& boxes, const std::vector<double>& scores, double iou_threshold,
                                 int64_t max_keep) {
  PNP_CHECK(boxes.size() == scores.size(), "rotated_nms: ", boxes.size(), " boxes but ", scores.size(), " scores");
  std::vector<int64_t> order(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int64_t i, int64_t j) { return scores[size_t(i)] > scores[size_t(j)]; });
  std::vector<int64_t> kept;
  for (int64_t i : order) {
    if (max_keep >= 0 && int64_t(kept.size()) >= max_keep) break;
    bool suppressed = false;
    for (int64_t k : kept)
      if (bev_iou(boxes[size_t(i)], boxes[size_t(k)]) > iou_threshold) {
        suppressed = true;
        break;
      }
    if (!suppressed) kept.push_back(i);
  }
  return kept;
}

}  // namespace pnp
