// conv2d forward and backward; see conv.h.
#include "autograd/ops/conv.h"

#include <algorithm>
#include <cstring>
#include <type_traits>

#include "autograd/error.h"
#include "autograd/ops/channels_last.h"
#include "autograd/ops/conv_kernels.h"
#include "autograd/ops/linalg.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {

ConvGeometry geometry(const Shape& x, const Shape& w, const Conv2dOptions& o) {
  PNP_CHECK(x.size() == 4, "conv2d: input must be [N, C, H, W], got ", shape_str(x));
  PNP_CHECK(w.size() == 4, "conv2d: weight must be [F, C/groups, KH, KW], got ", shape_str(w));
  ConvGeometry g{};
  g.n = x[0], g.c = x[1], g.h = x[2], g.w = x[3];
  g.f = w[0], g.kh = w[2], g.kw = w[3];
  g.sh = o.stride[0], g.sw = o.stride[1], g.ph = o.padding[0], g.pw = o.padding[1];
  g.dh = o.dilation[0], g.dw = o.dilation[1], g.groups = o.groups;
  PNP_CHECK(g.sh > 0 && g.sw > 0 && g.dh > 0 && g.dw > 0 && g.ph >= 0 && g.pw >= 0 && g.groups > 0,
            "conv2d: stride and dilation must be positive and padding non-negative");
  PNP_CHECK(g.c % g.groups == 0 && g.f % g.groups == 0, "conv2d: ", g.c, " input channels and ", g.f, " filters must both divide into ",
            g.groups, " groups");
  g.cg = g.c / g.groups, g.fg = g.f / g.groups;
  PNP_CHECK(w[1] == g.cg, "conv2d: weight ", shape_str(w), " expects ", w[1] * g.groups, " input channels but input ", shape_str(x),
            " has ", g.c, " (groups = ", g.groups, ")");
  g.ho = (g.h + 2 * g.ph - g.dh * (g.kh - 1) - 1) / g.sh + 1;
  g.wo = (g.w + 2 * g.pw - g.dw * (g.kw - 1) - 1) / g.sw + 1;
  PNP_CHECK(g.ho > 0 && g.wo > 0, "conv2d: kernel ", g.kh, "x", g.kw, " (dilation ", g.dh, "x", g.dw, ") does not fit input ", shape_str(x),
            " with padding ", g.ph, "x", g.pw);
  return g;
}

// col[r, q - p0] for r in [0, K), output pixels q in [p0, p1) of one image's group.
// x points at channel 0 of the group; ld is the column matrix's row length (p1 - p0).
template <class T>
void im2col(const ConvGeometry& g, const T* x, int64_t p0, int64_t p1, T* col) {
  const int64_t ld = p1 - p0, rows = g.k();
#pragma omp parallel for if (rows * ld > (1 << 15))
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t c = r / (g.kh * g.kw), a = (r / g.kw) % g.kh, b = r % g.kw;
    const T* plane = x + c * g.h * g.w;
    T* dst = col + r * ld;
    for (int64_t q = p0; q < p1; ++q) {
      const int64_t i = q / g.wo, j = q % g.wo;
      const int64_t ih = i * g.sh - g.ph + a * g.dh, iw = j * g.sw - g.pw + b * g.dw;
      dst[q - p0] = (ih >= 0 && ih < g.h && iw >= 0 && iw < g.w) ? plane[ih * g.w + iw] : T(0);
    }
  }
}

// dx += col2im(dcol) for output pixels [p0, p1). Parallel over channels (no write conflicts).
template <class T>
void col2im_add(const ConvGeometry& g, const T* dcol, int64_t p0, int64_t p1, T* dx) {
  const int64_t ld = p1 - p0;
#pragma omp parallel for if (g.k() * ld > (1 << 15))
  for (int64_t c = 0; c < g.cg; ++c) {
    T* plane = dx + c * g.h * g.w;
    for (int64_t a = 0; a < g.kh; ++a)
      for (int64_t b = 0; b < g.kw; ++b) {
        const T* src = dcol + ((c * g.kh + a) * g.kw + b) * ld;
        for (int64_t q = p0; q < p1; ++q) {
          const int64_t i = q / g.wo, j = q % g.wo;
          const int64_t ih = i * g.sh - g.ph + a * g.dh, iw = j * g.sw - g.pw + b * g.dw;
          if (ih >= 0 && ih < g.h && iw >= 0 && iw < g.w) plane[ih * g.w + iw] += src[q - p0];
        }
      }
  }
}

// Output pixels per im2col chunk: about 4 MiB of column matrix.
int64_t chunk_pixels(const ConvGeometry& g, size_t elem) {
  const int64_t budget = int64_t((4u << 20) / elem);
  return std::min(g.p(), std::max<int64_t>(32, budget / std::max<int64_t>(g.k(), 1) / 32 * 32));
}

template <class T>
void conv_forward(const ConvGeometry& g, const T* x, const T* w, const T* bias, T* y) {
  const int64_t K = g.k(), P = g.p(), chunk = chunk_pixels(g, sizeof(T));
  const bool one_to_one = g.kh == 1 && g.kw == 1 && g.sh == 1 && g.sw == 1 && g.ph == 0 && g.pw == 0;
  Tensor<T> col = one_to_one ? Tensor<T>() : Tensor<T>::empty({K * chunk});
  for (int64_t n = 0; n < g.n; ++n)
    for (int64_t gr = 0; gr < g.groups; ++gr) {
      const T* xg = x + (n * g.c + gr * g.cg) * g.h * g.w;
      const T* wg = w + gr * g.fg * K;
      T* yg = y + (n * g.f + gr * g.fg) * P;
      if (one_to_one) {  // a 1x1 stride-1 convolution is a plain product with the image
        gemm<T>(false, false, g.fg, P, K, T(1), wg, K, xg, P, T(0), yg, P);
      } else {
        for (int64_t p0 = 0; p0 < P; p0 += chunk) {
          const int64_t p1 = std::min(P, p0 + chunk);
          im2col(g, xg, p0, p1, col.data());
          gemm<T>(false, false, g.fg, p1 - p0, K, T(1), wg, K, col.data(), p1 - p0, T(0), yg + p0, P);
        }
      }
      if (bias)
        for (int64_t f = 0; f < g.fg; ++f) {
          const T b = bias[gr * g.fg + f];
          T* row = yg + f * P;
          for (int64_t q = 0; q < P; ++q) row[q] += b;
        }
    }
}

template <class T>
void conv_backward(const ConvGeometry& g, const T* x, const T* w, const T* dy, T* dx, T* dw, T* dbias) {
  const int64_t K = g.k(), P = g.p(), chunk = chunk_pixels(g, sizeof(T));
  Tensor<T> col = dw ? Tensor<T>::empty({K * chunk}) : Tensor<T>();
  Tensor<T> dcol = dx ? Tensor<T>::empty({K * chunk}) : Tensor<T>();
  if (dx) std::memset(static_cast<void*>(dx), 0, size_t(g.n * g.c * g.h * g.w) * sizeof(T));
  if (dw) std::memset(static_cast<void*>(dw), 0, size_t(g.f * K) * sizeof(T));
  for (int64_t n = 0; n < g.n; ++n)
    for (int64_t gr = 0; gr < g.groups; ++gr) {
      const T* xg = dw ? x + (n * g.c + gr * g.cg) * g.h * g.w : nullptr;  // x is saved only for dW
      const T* wg = dx ? w + gr * g.fg * K : nullptr;                      // w only for dX
      const T* dyg = dy + (n * g.f + gr * g.fg) * P;
      for (int64_t p0 = 0; p0 < P; p0 += chunk) {
        const int64_t p1 = std::min(P, p0 + chunk), pc = p1 - p0;
        if (dw) {  // dW[fg, K] += dY[fg, pc] col^T[pc, K]
          im2col(g, xg, p0, p1, col.data());
          gemm<T>(false, true, g.fg, K, pc, T(1), dyg + p0, P, col.data(), pc, T(1), dw + gr * g.fg * K, K);
        }
        if (dx) {  // dcol[K, pc] = W^T[K, fg] dY[fg, pc]
          gemm<T>(true, false, K, pc, g.fg, T(1), wg, K, dyg + p0, P, T(0), dcol.data(), pc);
          col2im_add(g, dcol.data(), p0, p1, dx + (n * g.c + gr * g.cg) * g.h * g.w);
        }
      }
    }
  if (dbias) {
    for (int64_t f = 0; f < g.f; ++f) dbias[f] = T(0);
    for (int64_t n = 0; n < g.n; ++n)
      for (int64_t f = 0; f < g.f; ++f) {
        const T* row = dy + (n * g.f + f) * P;
        T acc = 0;
        for (int64_t q = 0; q < P; ++q) acc += row[q];
        dbias[f] += acc;
      }
  }
}

// The channels-last fallback (double, or float without our kernel) runs the NCHW kernels above on
// permuted copies (tests only; the fast path has none).
template <class T>
Var<T> conv2d_any(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options, bool nhwc) {
  PNP_PROFILE_OP("conv2d");
  if (nhwc) {
    PNP_CHECK(x.dim() == 4, "conv2d_nhwc: input must be [N, H, W, C], got ", shape_str(x.shape()));
    PNP_CHECK(weight.dim() == 4 && weight.size(1) * options.groups == x.size(3), "conv2d_nhwc: weight ", shape_str(weight.shape()),
              " expects ", weight.dim() == 4 ? weight.size(1) * options.groups : 0, " input channels but input ", shape_str(x.shape()),
              " has ", x.size(3), " (channels last)");
  }
  const Shape x_nchw = nhwc ? Shape{x.size(0), x.size(3), x.size(1), x.size(2)} : x.shape();
  ConvGeometry g = geometry(x_nchw, weight.shape(), options);
  PNP_CHECK(!nhwc || g.groups == 1, "conv2d_nhwc: groups must be 1, got ", g.groups);
  if (bias.defined()) PNP_CHECK(bias.shape() == Shape{g.f}, "conv2d: bias must be [", g.f, "], got ", shape_str(bias.shape()));
  bool fast = false;
  if constexpr (std::is_same_v<T, float>) fast = conv2d_f32_fast_available();
  g.nhwc = nhwc && fast;  // the kernels' layout; the fallback runs NCHW on copies
  const bool copies = nhwc && !fast;
  // One GEMM-equivalent. The fast path reports it here; the plain path's gemm calls report theirs.
  const double flops = 2.0 * double(g.n) * double(g.f) * double(g.k()) * double(g.p());
  const Shape y_nchw{g.n, g.f, g.ho, g.wo};
  Tensor<T> y = Tensor<T>::empty(nhwc && fast ? Shape{g.n, g.ho, g.wo, g.f} : y_nchw);  // [N, HO, WO, F] (fast NHWC) or [N, F, HO, WO]
  const T* bias_data = bias.defined() ? bias.value().data() : nullptr;
  // dW reads x, dX reads w: save each only when the other needs a gradient.
  Tensor<T> xv = weight.requires_grad() ? (copies ? nhwc_to_nchw_tensor(x.value()) : x.value()) : Tensor<T>();
  Tensor<T> wv = x.requires_grad() ? weight.value() : Tensor<T>();
  if (fast) {
    profile_add_flops(flops);
    if constexpr (std::is_same_v<T, float>) conv2d_forward_f32(g, x.value().data(), weight.value().data(), bias_data, y.data());
  } else {
    const Tensor<T> xc = copies ? (xv.defined() ? xv : nhwc_to_nchw_tensor(x.value())) : x.value();
    conv_forward<T>(g, xc.data(), weight.value().data(), bias_data, y.data());
    if (copies) y = nchw_to_nhwc_tensor(y);
  }
  const Shape x_shape = x_nchw, w_shape = weight.shape();
  return record_op<T>("conv2d", std::move(y), {&x, &weight, bias.defined() ? &bias : nullptr},
                      [g, xv, wv, x_shape, w_shape, flops, fast, copies](const Tensor<T>& gy, GradSink<T>& sink) {
                        // The kernels' layout: x_shape is NCHW, so NHWC buffers take the permuted shape.
                        const Shape dx_shape = g.nhwc ? Shape{x_shape[0], x_shape[2], x_shape[3], x_shape[1]} : x_shape;
                        Tensor<T> dx = sink.needs(0) ? Tensor<T>::empty(dx_shape) : Tensor<T>();  // x's shape in the kernels' layout
                        Tensor<T> dw = sink.needs(1) ? Tensor<T>::empty(w_shape) : Tensor<T>();
                        Tensor<T> db = sink.needs(2) ? Tensor<T>::empty({g.f}) : Tensor<T>();
                        T* pdx = dx.defined() ? dx.data() : nullptr;
                        T* pdw = dw.defined() ? dw.data() : nullptr;
                        T* pdb = db.defined() ? db.data() : nullptr;
                        if (fast) {
                          profile_add_flops(flops * double(int(sink.needs(0)) + int(sink.needs(1))));
                          if constexpr (std::is_same_v<T, float>) conv2d_backward_f32(g, xv.data(), wv.data(), gy.data(), pdx, pdw, pdb);
                        } else {
                          const Tensor<T> gc = copies ? nhwc_to_nchw_tensor(gy) : gy;
                          conv_backward<T>(g, xv.data(), wv.data(), gc.data(), pdx, pdw, pdb);
                          if (copies && dx.defined()) dx = nchw_to_nhwc_tensor(dx);
                        }
                        if (dx.defined()) sink.add(0, std::move(dx));
                        if (dw.defined()) sink.add(1, std::move(dw));
                        if (db.defined()) sink.add(2, std::move(db));
                      });
}

}  // namespace

template <class T>
Var<T> conv2d(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options) {
  return conv2d_any(x, weight, bias, options, false);
}

template <class T>
Var<T> conv2d_nhwc(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& options) {
  return conv2d_any(x, weight, bias, options, true);
}

template Var<float> conv2d(const Var<float>&, const Var<float>&, const Var<float>&, const Conv2dOptions&);
template Var<double> conv2d(const Var<double>&, const Var<double>&, const Var<double>&, const Conv2dOptions&);
template Var<float> conv2d_nhwc(const Var<float>&, const Var<float>&, const Var<float>&, const Conv2dOptions&);
template Var<double> conv2d_nhwc(const Var<double>&, const Var<double>&, const Var<double>&, const Conv2dOptions&);

}  // namespace pnp
