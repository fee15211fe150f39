// Bird's-eye-view geometry of rotated boxes: corners, exact intersection area of two rotated
// rectangles (convex polygon clipping), IoU, and rotated non-maximum suppression. Used by the
// detection decoder (NMS at IoU 0.1), the training targets (Appendix B's IoU rule) and the system
// metrics (AP at BEV IoU 0.1 / 0.5).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace pnp {

struct BevBox {
  double x = 0, y = 0;           // centre, metres
  double width = 0, length = 0;  // across and along the heading
  double yaw = 0;                // heading of the length axis, radians from +x
};

// Corners counter-clockwise, starting front-left.
std::array<std::array<double, 2>, 4> box_corners(const BevBox& box);

double box_area(const BevBox& box);
// Whether the point (x, y) lies inside the box or on its edge.
bool box_contains(const BevBox& box, double x, double y);
// Exact area of the intersection of two rotated rectangles.
double intersection_area(const BevBox& a, const BevBox& b);
// Intersection over union; 0 when both areas are 0.
double bev_iou(const BevBox& a, const BevBox& b);

// Indices of the kept boxes, best score first: a box is dropped when its IoU with a kept box
// of higher score exceeds `iou_threshold`. Equal scores keep the lower index first. At most
// `max_keep` boxes (< 0: no limit).
std::vector<int64_t> rotated_nms(const std::vector<BevBox>& boxes, const std::vector<double>& scores, double iou_threshold,
                                 int64_t max_keep = -1);

}  // namespace pnp
