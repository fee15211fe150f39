// The float fast path of conv2d: implicit GEMMs through the packed SGEMM driver; see
// conv_kernels.h. The double path (conv.cpp) is the plain im2col + GEMM one, and the tests
// compare the two.
#include <algorithm>
#include <cstring>
#include <vector>

#include "autograd/gemm_kernel.h"
#include "autograd/ops/conv_kernels.h"
#include "autograd/tensor.h"

namespace pnp {

namespace {

constexpr int64_t NR = kGemmNR;

// Writes col[r, q0 .. q0 + count) of one kernel row r = (channel plane, a, b) to dst, one value
// every `step` floats: the output pixels are walked a row segment at a time, and each segment is
// one clipped copy from the input row it reads.
void im2col_run(const ConvGeometry& g, const float* plane, int64_t a, int64_t b, int64_t q0, int64_t count, float* dst,
                int64_t step) {
  int64_t i = q0 / g.wo, j = q0 % g.wo, t = 0;
  while (t < count) {
    const int64_t len = std::min(count - t, g.wo - j);
    const int64_t ih = i * g.sh - g.ph + a * g.dh;
    float* d = dst + t * step;
    if (ih < 0 || ih >= g.h) {
      for (int64_t u = 0; u < len; ++u) d[u * step] = 0.0f;
    } else {
      const float* row = plane + ih * g.w;
      const int64_t iw0 = j * g.sw - g.pw + b * g.dw;
      // u is valid when 0 <= iw0 + u * sw < w.
      const int64_t lo = std::min(len, iw0 >= 0 ? int64_t(0) : (-iw0 + g.sw - 1) / g.sw);
      const int64_t hi = std::clamp<int64_t>(iw0 >= g.w ? 0 : (g.w - 1 - iw0) / g.sw + 1, lo, len);
      for (int64_t u = 0; u < lo; ++u) d[u * step] = 0.0f;
      if (g.sw == 1 && step == 1) {
        std::memcpy(d + lo, row + iw0 + lo, size_t(hi - lo) * sizeof(float));
      } else {
        for (int64_t u = lo; u < hi; ++u) d[u * step] = row[iw0 + u * g.sw];
      }
      for (int64_t u = hi; u < len; ++u) d[u * step] = 0.0f;
    }
    t += len;
    j = 0;
    ++i;
  }
}

struct KernelOffset {
  int64_t c, a, b;
};
KernelOffset decode(const ConvGeometry& g, int64_t r) { return {r / (g.kh * g.kw), (r / g.kw) % g.kh, r % g.kw}; }

// B panel of the forward GEMM: rows r in [k0, k0 + kc), pixel columns [n0, n0 + nc).
void pack_col(const ConvGeometry& g, const float* x, int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
  for (int64_t jj = 0; jj < nc; jj += NR) {
    const int64_t cols = std::min(NR, nc - jj);
    float* panel = dst + (jj / NR) * kc * NR;
    for (int64_t p = 0; p < kc; ++p) {
      const KernelOffset o = decode(g, k0 + p);
      float* d = panel + p * NR;
      im2col_run(g, x + o.c * g.h * g.w, o.a, o.b, n0 + jj, cols, d, 1);
      for (int64_t t = cols; t < NR; ++t) d[t] = 0.0f;
    }
  }
}

// B panel of the weight-gradient GEMM, col^T: pixel rows [k0, k0 + kc), kernel-row columns [n0, n0 + nc).
void pack_col_transposed(const ConvGeometry& g, const float* x, int64_t k0, int64_t kc, int64_t n0, int64_t nc,
                         float* dst) {
  for (int64_t jj = 0; jj < nc; jj += NR) {
    const int64_t cols = std::min(NR, nc - jj);
    float* panel = dst + (jj / NR) * kc * NR;
    for (int64_t t = 0; t < cols; ++t) {
      const KernelOffset o = decode(g, n0 + jj + t);
      im2col_run(g, x + o.c * g.h * g.w, o.a, o.b, k0, kc, panel + t, NR);
    }
    for (int64_t t = cols; t < NR; ++t)
      for (int64_t p = 0; p < kc; ++p) panel[p * NR + t] = 0.0f;
  }
}

// y[fg, P] = beta y + W[fg, K] col(x), for one image and one group.
void implicit_conv(const ConvGeometry& g, const float* x, const float* w, float beta, float* y) {
  const int64_t K = g.k(), P = g.p();
  sgemm_driver(
      g.fg, P, K, 1.0f,
      [=](int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) {
        gemm_pack_a_rowmajor(w, K, false, m0, mc, k0, kc, dst);
      },
      [&g, x](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) { pack_col(g, x, k0, kc, n0, nc, dst); },
      beta, y, P);
}

// dx = col2im(W^T dY) a chunk of pixels at a time, for one image and group (strided convolutions).
void dx_by_col2im(const ConvGeometry& g, const float* w, const float* dy, float* dx) {
  const int64_t K = g.k(), P = g.p();
  const int64_t chunk = std::clamp<int64_t>((1 << 20) / std::max<int64_t>(K, 1) / NR * NR, NR, P);
  Tensor<float> dcol = Tensor<float>::empty({K * chunk});
  std::memset(dx, 0, size_t(g.cg * g.h * g.w) * sizeof(float));
  for (int64_t p0 = 0; p0 < P; p0 += chunk) {
    const int64_t pc = std::min(chunk, P - p0);
    sgemm_packed(true, false, K, pc, g.fg, 1.0f, w, K, dy + p0, P, 0.0f, dcol.data(), pc);
#pragma omp parallel for
    for (int64_t c = 0; c < g.cg; ++c) {
      float* plane = dx + c * g.h * g.w;
      for (int64_t a = 0; a < g.kh; ++a)
        for (int64_t b = 0; b < g.kw; ++b) {
          const float* src = dcol.data() + ((c * g.kh + a) * g.kw + b) * pc;
          for (int64_t q = p0; q < p0 + pc; ++q) {
            const int64_t i = q / g.wo, j = q % g.wo;
            const int64_t ih = i * g.sh - g.ph + a * g.dh, iw = j * g.sw - g.pw + b * g.dw;
            if (ih >= 0 && ih < g.h && iw >= 0 && iw < g.w) plane[ih * g.w + iw] += src[q - p0];
          }
        }
    }
  }
}

}  // namespace

bool conv2d_f32_fast_available() { return sgemm_kernel_available(); }

void conv2d_forward_f32(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  const int64_t K = g.k(), P = g.p();
  ConvGeometry one = g;  // a single group's view: cg input planes, fg filters
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  for (int64_t n = 0; n < g.n; ++n)
    for (int64_t gr = 0; gr < g.groups; ++gr)
      implicit_conv(one, x + (n * g.c + gr * g.cg) * g.h * g.w, w + gr * g.fg * K, 0.0f,
                    y + (n * g.f + gr * g.fg) * P);
  if (bias) {
#pragma omp parallel for collapse(2) if (g.n * g.f * P > (1 << 16))
    for (int64_t n = 0; n < g.n; ++n)
      for (int64_t f = 0; f < g.f; ++f) {
        float* row = y + (n * g.f + f) * P;
        const float bv = bias[f];
        for (int64_t q = 0; q < P; ++q) row[q] += bv;
      }
  }
}

void conv2d_backward_f32(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw,
                         float* dbias) {
  const int64_t K = g.k(), P = g.p();
  ConvGeometry one = g;
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  if (dw) {
    for (int64_t gr = 0; gr < g.groups; ++gr)
      for (int64_t n = 0; n < g.n; ++n) {
        const float* xg = x + (n * g.c + gr * g.cg) * g.h * g.w;
        const float* dyg = dy + (n * g.f + gr * g.fg) * P;
        sgemm_driver(
            g.fg, K, P, 1.0f,
            [=](int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) {
              gemm_pack_a_rowmajor(dyg, P, false, m0, mc, k0, kc, dst);
            },
            [&one, xg](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
              pack_col_transposed(one, xg, k0, kc, n0, nc, dst);
            },
            n == 0 ? 0.0f : 1.0f, dw + gr * g.fg * K, K);
      }
  }
  if (dx) {
    // A stride-1 convolution's input gradient is itself a convolution: of dY, with the kernel
    // flipped in space and its channel axes swapped, padded by dil * (k - 1) - pad.
    const int64_t fph = g.dh * (g.kh - 1) - g.ph, fpw = g.dw * (g.kw - 1) - g.pw;
    const bool as_conv = g.sh == 1 && g.sw == 1 && fph >= 0 && fpw >= 0;
    std::vector<float> flipped;
    ConvGeometry back = one;
    if (as_conv) {
      back.c = g.fg, back.h = g.ho, back.w = g.wo, back.f = g.cg, back.cg = g.fg, back.fg = g.cg;
      back.ho = g.h, back.wo = g.w, back.ph = fph, back.pw = fpw;
      flipped.resize(size_t(g.f * K));
    }
    for (int64_t gr = 0; gr < g.groups; ++gr) {
      const float* wg = w + gr * g.fg * K;
      if (as_conv) {
        float* fl = flipped.data() + gr * g.fg * K;  // [cg, fg, kh, kw]
        for (int64_t f = 0; f < g.fg; ++f)
          for (int64_t c = 0; c < g.cg; ++c)
            for (int64_t a = 0; a < g.kh; ++a)
              for (int64_t b = 0; b < g.kw; ++b)
                fl[((c * g.fg + f) * g.kh + a) * g.kw + b] =
                    wg[((f * g.cg + c) * g.kh + (g.kh - 1 - a)) * g.kw + (g.kw - 1 - b)];
      }
      for (int64_t n = 0; n < g.n; ++n) {
        const float* dyg = dy + (n * g.f + gr * g.fg) * P;
        float* dxg = dx + (n * g.c + gr * g.cg) * g.h * g.w;
        if (as_conv)
          implicit_conv(back, dyg, flipped.data() + gr * g.fg * K, 0.0f, dxg);
        else
          dx_by_col2im(one, wg, dyg, dxg);
      }
    }
  }
  if (dbias) {
#pragma omp parallel for if (g.f * P > (1 << 16))
    for (int64_t f = 0; f < g.f; ++f) {
      double acc = 0;
      for (int64_t n = 0; n < g.n; ++n) {
        const float* row = dy + (n * g.f + f) * P;
        float part = 0;
        for (int64_t q = 0; q < P; ++q) part += row[q];
        acc += part;
      }
      dbias[f] = float(acc);
    }
  }
}

}  // namespace pnp
