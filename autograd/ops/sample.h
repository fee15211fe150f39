// Bilinear sampling of a feature map at real-valued points (PnPNet's BilinearInterp).
//   map [C, H, W], points [K, 2] holding (u, v) = (column, row) in pixel units, pixel centres
//   at integers: (0, 0) is the centre of the top-left cell, (W - 1, H - 1) of the bottom-right.
//   out[k, c] = sum over the 4 cells (x0 + a, y0 + b), a, b in {0, 1}, x0 = floor(u), y0 = floor(v),
//               of (a ? u - x0 : 1 - u + x0) (b ? v - y0 : 1 - v + y0) map[c, y0 + b, x0 + a],
//               where cells outside the map count as 0.
// This equals torch.nn.functional.grid_sample(map[None], grid, mode="bilinear",
// padding_mode="zeros", align_corners=True) with grid = (2u / (W - 1) - 1, 2v / (H - 1) - 1).
// Gradients flow to the map (the same weights, scattered) and to the points
// (d/du, d/dv of the weights; at integer u or v the one-sided derivative of the floor cell,
// as PyTorch does).
// bilinear_sample_nhwc: the same on a channels-last map [H, W, C] (one cell's channels
// contiguous), the same values and gradients bit for bit.
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> bilinear_sample(const Var<T>& map, const Var<T>& points);
template <class T>
Var<T> bilinear_sample_nhwc(const Var<T>& map, const Var<T>& points);

}  // namespace pnp
