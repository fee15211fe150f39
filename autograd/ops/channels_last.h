// Channels-last (NHWC) tensors and the ops the backbone runs on them, beside conv2d_nhwc
// (ops/conv.h):
//   nchw_to_nhwc(x)                   [N, C, H, W] -> [N, H, W, C]; dx = nhwc_to_nchw(g)
//   nhwc_to_nchw(x)                   [N, H, W, C] -> [N, C, H, W]; dx = nchw_to_nhwc(g)
//   group_norm_nhwc(x, G, w, b, eps, relu)
//                                     group_norm (ops/nn_ops.h) of x [N, H, W, C] over its C
//                                     axis, the same statistics and gradients in NHWC; with
//                                     relu, relu(group_norm(x)) in the same pass (the bits of the
//                                     two ops, one pass over memory fewer)
//   upsample_nearest_nhwc(x, f)       [N, H, W, C] -> [N, H f, W f, C]; dx sums each f x f
//                                     block, the same additions in the same order as
//                                     upsample_nearest (the same bits)
// relu, add and the other elementwise ops need no layout of their own.
//
// Note [Channels-last backbone]
//   The backbone and the detection header (pnpnet/backbone.h) run channels-last from the sparse
//   input layer's output (sparse_conv2d writes NHWC directly) to the header's last convolution:
//   conv2d_nhwc, group_norm_nhwc (its ReLU fused), add_n_relu and upsample_nearest_nhwc, as PyTorch's
//   channels_last runs a CNN. Our convolution kernels work in NHWC (Note [NHWC convolution]), so
//   an NCHW network paid two layout copies per convolution (into NHWC and back); channels-last
//   pays one zero-padding copy. F_bev stays NHWC (the tracker samples it with
//   bilinear_sample_nhwc, ops/sample.h); only the header's output changes layout, once. The convolutions give conv2d's bits;
//   group_norm_nhwc sums its statistics in another order than group_norm (its last bits differ), so training from one seed logged other
//   last digits from this change on (docs/architecture.md, Note [GEMM kernel]).
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> nchw_to_nhwc(const Var<T>& x);
// dst[n, j, i] = src[n, i, j] for each of n images of [rows, cols], in 16 x 16 tiles: the copy
// under the layout changes, for kernels that hold raw buffers.
template <class T>
void transpose_images(const T* src, int64_t images, int64_t rows, int64_t cols, T* dst);
// The same copies of plain tensors (no tape), for kernels that need the other layout.
template <class T>
Tensor<T> nchw_to_nhwc_tensor(const Tensor<T>& x);
template <class T>
Tensor<T> nhwc_to_nchw_tensor(const Tensor<T>& x);
template <class T>
Var<T> nhwc_to_nchw(const Var<T>& x);
template <class T>
Var<T> group_norm_nhwc(const Var<T>& x, int64_t groups, const Var<T>& weight, const Var<T>& bias, double eps = 1e-5, bool relu = false);
template <class T>
Var<T> upsample_nearest_nhwc(const Var<T>& x, int64_t factor);

}  // namespace pnp
