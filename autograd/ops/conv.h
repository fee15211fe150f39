// 2-D convolution (cross-correlation, as PyTorch's conv2d), NCHW.
//   x [N, C, H, W], weight [F, C/groups, KH, KW], bias [F] (optional: an undefined Var)
//   y [N, F, HO, WO], HO = (H + 2 pad_h - dil_h (KH - 1) - 1) / stride_h + 1 (likewise WO)
//   y[n, f, i, j] = bias[f] + sum_{c, a, b} weight[f, c, a, b] x[n, g C/groups + c, i s_h - p_h + a d_h, j s_w - p_w + b d_w]
// Backward: dweight = dY col^T, dx = col2im(W^T dY), dbias = sum of dY over n, i, j.
// double: GEMMs over explicit im2col chunks of about 4 MiB. float (with our AVX-512 kernel):
// implicit GEMMs over a zero-padded NHWC copy of each operand (ops/conv_kernels.h, Note [NHWC
// convolution] in conv_f32.cpp).
//
// conv2d_nhwc: the same convolution on channels-last tensors, x [N, H, W, C] -> y [N, HO, WO, F]
// (weight and bias as above, so a checkpoint serves both), groups 1 only: PyTorch's
// channels_last. The float kernels then copy nothing but the zero-padded operands (none for a
// 1x1 stride-1 input; dW packs dY from the tensor), and the
// forward, dX and dW carry the same bits as conv2d's (the bias gradient is summed in another
// order). double, or float without our kernel, runs conv2d's kernels on permuted copies. Note
// [Channels-last backbone] (autograd/ops/channels_last.h) says where it is used.
#pragma once

#include <array>

#include "autograd/var.h"

namespace pnp {

struct Conv2dOptions {
  std::array<int64_t, 2> stride{1, 1};
  std::array<int64_t, 2> padding{0, 0};
  std::array<int64_t, 2> dilation{1, 1};
  int64_t groups = 1;
  Conv2dOptions& set_stride(int64_t s) {
    stride = {s, s};
    return *this;
  }
  Conv2dOptions& set_padding(int64_t p) {
    padding = {p, p};
    return *this;
  }
  Conv2dOptions& set_dilation(int64_t d) {
    dilation = {d, d};
    return *this;
  }
  Conv2dOptions& set_groups(int64_t g) {
    groups = g;
    return *this;
  }
};

template <class T>
Var<T> conv2d(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options = {});
template <class T>
Var<T> conv2d_nhwc(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options = {});

}  // namespace pnp
