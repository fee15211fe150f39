// 2-D convolution (cross-correlation, as PyTorch's conv2d), NCHW.
//   x [N, C, H, W], weight [F, C/groups, KH, KW], bias [F] (optional: an undefined Var)
//   y [N, F, HO, WO], HO = (H + 2 pad_h - dil_h (KH - 1) - 1) / stride_h + 1 (likewise WO)
//   y[n, f, i, j] = bias[f] + sum_{c, a, b} weight[f, c, a, b] x[n, g C/groups + c, i s_h - p_h + a d_h, j s_w - p_w + b d_w]
// Backward: dweight = dY col^T, dx = col2im(W^T dY), dbias = sum of dY over n, i, j.
// double: GEMMs over explicit im2col chunks of about 4 MiB. float (with our AVX-512 kernel):
// implicit GEMMs that pack the im2col panels from the image (ops/conv_kernels.h); they hold a
// zero-padded copy of the input and the output over the padded width, both from the tensor cache.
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

}  // namespace pnp
