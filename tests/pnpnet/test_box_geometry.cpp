// Rotated-box BEV geometry against overlaps computed by hand, point containment, and rotated NMS.
#include <gtest/gtest.h>

#include <cmath>

#include "pnpnet/box_geometry.h"

using namespace pnp;

namespace {
BevBox box(double x, double y, double w, double l, double yaw) { return BevBox{x, y, w, l, yaw}; }
}  // namespace

TEST(BoxGeometry, CornersAreCounterClockwise) {
  const auto c = box_corners(box(1, 2, 2, 4, M_PI / 2));  // length along +y
  EXPECT_NEAR(c[0][0], 0, 1e-12);                         // front-left: 2 m ahead (+y), 1 m left (-x)
  EXPECT_NEAR(c[0][1], 4, 1e-12);
  double twice = 0;
  for (int i = 0; i < 4; ++i) twice += c[size_t(i)][0] * c[size_t((i + 1) % 4)][1] - c[size_t(i)][1] * c[size_t((i + 1) % 4)][0];
  EXPECT_NEAR(twice / 2, 8, 1e-12);  // positive: counter-clockwise, area w * l
}

TEST(BoxGeometry, HandComputedOverlaps) {
  // Identical.
  EXPECT_NEAR(bev_iou(box(3, -1, 2, 4, 0.3), box(3, -1, 2, 4, 0.3)), 1.0, 1e-12);
  // Shifted 1 m along the length: 2 x 3 overlap, union 10.
  EXPECT_NEAR(intersection_area(box(0, 0, 2, 4, 0), box(1, 0, 2, 4, 0)), 6.0, 1e-12);
  EXPECT_NEAR(bev_iou(box(0, 0, 2, 4, 0), box(1, 0, 2, 4, 0)), 0.6, 1e-12);
  // A 2 x 2 square and itself turned 45 degrees: a regular octagon of area 8 (sqrt 2 - 1).
  const double octagon = 8 * (std::sqrt(2.0) - 1);
  EXPECT_NEAR(intersection_area(box(0, 0, 2, 2, 0), box(0, 0, 2, 2, M_PI / 4)), octagon, 1e-12);
  EXPECT_NEAR(bev_iou(box(0, 0, 2, 2, 0), box(0, 0, 2, 2, M_PI / 4)), octagon / (8 - octagon), 1e-12);
  // A 2 x 4 box and itself turned 90 degrees: the 2 x 2 middle, IoU 4 / 12.
  EXPECT_NEAR(bev_iou(box(5, 5, 2, 4, 0.2), box(5, 5, 2, 4, 0.2 + M_PI / 2)), 1.0 / 3.0, 1e-12);
  // Heading pi is the same rectangle.
  EXPECT_NEAR(bev_iou(box(0, 0, 1.8, 4.5, 0.4), box(0, 0, 1.8, 4.5, 0.4 + M_PI)), 1.0, 1e-12);
  // Containment: a 1 x 1 square inside a 3 x 3 one turned 30 degrees.
  EXPECT_NEAR(intersection_area(box(0.2, 0.1, 1, 1, 0), box(0, 0, 3, 3, M_PI / 6)), 1.0, 1e-12);
  EXPECT_NEAR(bev_iou(box(0.2, 0.1, 1, 1, 0), box(0, 0, 3, 3, M_PI / 6)), 1.0 / 9.0, 1e-12);
  // Corner overlap of two axis-aligned boxes: 0.5 x 1.
  EXPECT_NEAR(intersection_area(box(0, 0, 2, 2, 0), box(1.5, 1, 2, 2, 0)), 0.5, 1e-12);
  // A diamond (a sqrt 2 square turned 45 degrees) centred at (1, 0) has vertices (0, 0), (1, 1),
  // (2, 0), (1, -1); the square [-1, 1]^2 keeps its left half, the triangle (0, 0), (1, 1), (1, -1): area 1.
  EXPECT_NEAR(intersection_area(box(0, 0, 2, 2, 0), box(1, 0, std::sqrt(2.0), std::sqrt(2.0), M_PI / 4)), 1.0, 1e-12);
  // Disjoint and touching.
  EXPECT_EQ(bev_iou(box(0, 0, 2, 4, 0), box(10, 0, 2, 4, 0)), 0.0);
  EXPECT_NEAR(bev_iou(box(0, 0, 2, 4, 0), box(4, 0, 2, 4, 0)), 0.0, 1e-12);
  // Symmetric.
  const BevBox p = box(0.3, -0.2, 1.9, 4.6, 0.7), q = box(1.1, 0.4, 1.7, 4.1, -0.5);
  EXPECT_NEAR(bev_iou(p, q), bev_iou(q, p), 1e-12);
  EXPECT_GT(bev_iou(p, q), 0.1);
  EXPECT_LT(bev_iou(p, q), 0.6);
}

TEST(BoxGeometry, IntersectionMatchesAMonteCarloEstimate) {
  // A grid count of points inside both boxes, for arbitrary rotated pairs.
  auto inside = [](const BevBox& b, double x, double y) {
    const double c = std::cos(b.yaw), s = std::sin(b.yaw), dx = x - b.x, dy = y - b.y;
    return std::abs(c * dx + s * dy) <= b.length / 2 && std::abs(-s * dx + c * dy) <= b.width / 2;
  };
  const BevBox pairs[3][2] = {{box(0, 0, 2, 5, 0.3), box(1, 0.5, 2, 4, 1.2)},
                              {box(0, 0, 1, 6, 0), box(0, 0, 1, 6, M_PI / 2)},
                              {box(-1, 2, 3, 3, 0.1), box(0, 1, 2, 5, -0.9)}};
  for (const auto& pair : pairs) {
    const double h = 0.01;
    double count = 0;
    for (double x = -6; x < 6; x += h)
      for (double y = -6; y < 6; y += h) count += inside(pair[0], x, y) && inside(pair[1], x, y);
    EXPECT_NEAR(intersection_area(pair[0], pair[1]), count * h * h, 0.02);
  }
}

TEST(BoxGeometry, RotatedNms) {
  // Boxes 0 and 1 overlap (IoU 0.6), 2 is apart, 3 overlaps 2 a little (IoU 1/15 < 0.1).
  const std::vector<BevBox> boxes = {box(0, 0, 2, 4, 0), box(1, 0, 2, 4, 0), box(10, 0, 2, 4, 0), box(10, 2.5, 2, 4, M_PI / 2)};
  EXPECT_EQ(rotated_nms(boxes, {0.9, 0.95, 0.5, 0.4}, 0.1), (std::vector<int64_t>{1, 2, 3}));
  EXPECT_EQ(rotated_nms(boxes, {0.9, 0.95, 0.5, 0.4}, 0.7), (std::vector<int64_t>{1, 0, 2, 3}));
  EXPECT_EQ(rotated_nms(boxes, {0.9, 0.95, 0.5, 0.4}, 0.1, 2), (std::vector<int64_t>{1, 2}));
  EXPECT_EQ(rotated_nms(boxes, {0.5, 0.5, 0.5, 0.5}, 0.1), (std::vector<int64_t>{0, 2, 3}));  // ties: lower index first
  EXPECT_TRUE(rotated_nms({}, {}, 0.1).empty());
}

// A 4 m x 2 m box heading 90 degrees: its length runs along y.
TEST(BoxGeometry, ContainsAPointInItsOwnAxes) {
  const BevBox b{1, 2, 2, 4, M_PI / 2};
  EXPECT_TRUE(box_contains(b, 1, 2));
  EXPECT_TRUE(box_contains(b, 1.9, 3.9));
  EXPECT_TRUE(box_contains(b, 0, 0));  // a corner, on the edge
  EXPECT_FALSE(box_contains(b, 2.1, 2));
  EXPECT_FALSE(box_contains(b, 1, 4.1));
  EXPECT_FALSE(box_contains(b, 2.5, 2.5));  // inside were the box heading along x
  EXPECT_TRUE(box_contains(BevBox{1, 2, 2, 4, 0}, 2.5, 2.5));
}
