// Pooling and resampling of NCHW maps.
//   max_pool2d(x, k, stride, padding)  y = max over each window (padding counts as -inf);
//                                      dx: g routed to the first arg-max of each window
//   upsample_nearest(x, factor)        y[i, j] = x[i / f, j / f];      dx: sum of each f x f block
//   upsample_bilinear(x, factor, align_corners)   PyTorch's F.interpolate(mode="bilinear",
//       scale_factor=f): with align_corners = false the source coordinate of output pixel i is
//       max(0, (i + 0.5) / f - 0.5); with true it is i (H - 1) / (HO - 1). dx: the transposed weights.
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> max_pool2d(const Var<T>& x, int64_t kernel, int64_t stride = -1, int64_t padding = 0);
template <class T>
Var<T> upsample_nearest(const Var<T>& x, int64_t factor);
template <class T>
Var<T> upsample_bilinear(const Var<T>& x, int64_t factor, bool align_corners = false);

}  // namespace pnp
