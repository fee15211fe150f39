// The backbone's sparse input layer: the first convolution computed straight from the list of
// occupied voxels (data/voxelize.h), so its cost grows with the points and not with the grid. The
// input is binary occupancy, so
//   y[f, i, j] = bias[f] + sum over occupied (c, r, q) with r = i s - p + a, q = j s - p + b of weight[f, c, a, b],
// the dense conv2d of the occupancy grid (autograd/ops/conv.h) exactly, summed in another order.
// Only the weight and bias get gradients (the occupancy is data).
//   Forward: the cells bucketed by input row; every output row band on its own thread scatters
//   the weight columns of the rows' cells that reach it, row by row (so the writes stay in
//   cache), into an [HO, WO, F] buffer (contiguous over filters): the channels-last output
//   itself, or one transpose to NCHW. A pixel sums its contributions in (input row, channel,
//   column) order at any thread count.
//   Backward: dW[f, c, :, :] only gathers from cells of channel c, so channels are split over
//   threads: no races, and the result does not depend on the thread count.
#pragma once

#include "autograd/ops/conv.h"
#include "data/voxelize.h"
#include "layers/module.h"

namespace pnp {

// input: cells of a [C, H, W] grid; weight [F, C, KH, KW]; bias [F] or undefined.
// Returns [1, F, HO, WO], or [1, HO, WO, F] with channels_last. groups and dilation must be 1.
template <class T>
Var<T> sparse_conv2d(const OccupiedVoxels& input, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options,
                     bool channels_last = false);

// The layer: weight [out, in, k, k] and bias [out] with Conv2d's initialisation and names.
template <class T>
class SparseInputConv : public Module<T> {
 public:
  SparseInputConv(int64_t in, int64_t out, int64_t kernel, int64_t stride, Rng& rng);
  Var<T> forward(const OccupiedVoxels& voxels);       // [1, out, HO, WO]
  Var<T> forward_nhwc(const OccupiedVoxels& voxels);  // [1, HO, WO, out]
  Var<T> forward_dense(const Var<T>& occupancy);      // the same on a dense [1, in, H, W] grid

 private:
  Conv2dOptions options_;
  Var<T>* weight_;
  Var<T>* bias_;
};

}  // namespace pnp
