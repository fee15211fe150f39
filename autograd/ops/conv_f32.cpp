// The float fast path of conv2d: implicit GEMMs through the packed SGEMM driver; see
// conv_kernels.h. The double path (conv.cpp) is the plain im2col + GEMM one, and the tests
// compare the two.
#include <immintrin.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "autograd/gemm_kernel.h"
#include "autograd/ops/conv_kernels.h"
#include "autograd/tensor.h"

namespace pnp {

namespace {

constexpr int64_t NR = kGemmNR;

struct KernelOffset {
  int64_t c, a, b;
};

// A "shifted-plane" GEMM operand B[r, q]: row r reads plane rows[r].plane at
// (u + rows[r].dy, v + rows[r].dx) for the grid position q = u * grid_w + v, and is 0 outside
// the src_h x src_w plane. The forward convolution (rows = (c, a, b) over the stride-phase planes
// of x, see phase_split) and each stride phase of the input gradient (rows = (f, a, b), planes of
// dY) are both of this form.
struct ShiftedRow {
  int64_t plane, dy, dx;
};
struct ShiftedOperand {
  const float* base;  // plane i starts at base + i * src_h * src_w
  std::vector<ShiftedRow> rows;
  int64_t planes;          // number of planes
  int64_t src_h, src_w;    // the planes' extent
  int64_t grid_h, grid_w;  // the grid (the GEMM's N = grid_h * grid_w)
  int64_t grid_n() const { return grid_h * grid_w; }
  const float* plane(int64_t i) const { return base + i * src_h * src_w; }
};

// Copies the planes of `op` into a zero-padded buffer in which every row of a stride-1 operand
// reads one contiguous window: grid position (u, v) of row r sits at offset(r) + u * wp + v, so
// packing B is a plain copy with no bounds logic (pack_windows). Columns v >= grid_w of the
// padded grid are computed too and discarded.
struct PaddedOperand {
  Tensor<float> buffer;
  std::vector<int64_t> offsets;
  int64_t wp = 0;  // padded width = the padded grid's width
};

PaddedOperand pad_operand(const ShiftedOperand& op) {
  int64_t dy_min = 0, dy_max = 0, dx_min = 0, dx_max = 0;
  for (const ShiftedRow& r : op.rows) {
    dy_min = std::min(dy_min, r.dy), dy_max = std::max(dy_max, r.dy);
    dx_min = std::min(dx_min, r.dx), dx_max = std::max(dx_max, r.dx);
  }
  const int64_t top = -dy_min, left = -dx_min;
  const int64_t hp = std::max(op.src_h, op.grid_h + dy_max) + top;
  const int64_t wp = std::max(std::max(op.src_w, op.grid_w + dx_max) + left, op.grid_w);
  PaddedOperand out;
  out.wp = wp;
  // Slack past the last plane: windows of the last rows run over the padded grid's right edge.
  out.buffer = Tensor<float>::empty({op.planes * hp * wp + wp + 2 * NR});
  float* dst = out.buffer.data();
  std::memset(dst + op.planes * hp * wp, 0, size_t(wp + 2 * NR) * sizeof(float));
#pragma omp parallel for if (op.planes * hp * wp > (1 << 15))
  for (int64_t i = 0; i < op.planes; ++i) {
    float* plane = dst + i * hp * wp;
    const float* src = op.plane(i);
    for (int64_t y = 0; y < hp; ++y) {
      float* row = plane + y * wp;
      const int64_t sy = y - top;
      if (sy < 0 || sy >= op.src_h) {
        std::memset(row, 0, size_t(wp) * sizeof(float));
        continue;
      }
      std::memset(row, 0, size_t(left) * sizeof(float));
      std::memcpy(row + left, src + sy * op.src_w, size_t(op.src_w) * sizeof(float));
      std::memset(row + left + op.src_w, 0, size_t(wp - left - op.src_w) * sizeof(float));
    }
  }
  out.offsets.reserve(op.rows.size());
  for (const ShiftedRow& r : op.rows) out.offsets.push_back(r.plane * hp * wp + (r.dy + top) * wp + (r.dx + left));
  return out;
}

// B panels from contiguous windows: row r, columns [n0, n0 + nc) are base[offsets[r] + n0 ...].
// Whole NR-wide windows are copied (the buffer has slack; surplus columns are never stored).
__attribute__((target("avx512f"))) void pack_windows(const float* base, const int64_t* offsets, int64_t k0, int64_t kc, int64_t n0,
                                                     int64_t nc, float* dst) {
  for (int64_t jj = 0; jj < nc; jj += NR) {
    float* panel = dst + (jj / NR) * kc * NR;
    const float* col = base + n0 + jj;
    for (int64_t p = 0; p < kc; ++p) {
      const float* src = col + offsets[k0 + p];
      _mm512_store_ps(panel + p * NR, _mm512_loadu_ps(src));
      _mm512_store_ps(panel + p * NR + 16, _mm512_loadu_ps(src + 16));
    }
  }
}

// C[m, grid_h * grid_w] = A[m, k] B (+ bias[i] on row i), where B's k rows are the windows at
// `offsets` of a padded buffer (A row-major with lda = k). The GEMM runs over the padded grid
// (grid_h x wp) and the valid columns are copied out.
void window_gemm(int64_t m, const float* a, const PaddedOperand& padded, const int64_t* offsets, int64_t k, int64_t grid_h, int64_t grid_w,
                 float* c, const float* bias) {
  const int64_t n = grid_h * grid_w, np = grid_h * padded.wp;
  Tensor<float> wide = Tensor<float>::empty({m * np});  // [m, grid_h, wp]
  sgemm_driver(
      m, np, k, 1.0f,
      [=](int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) { gemm_pack_a_rowmajor(a, k, false, m0, mc, k0, kc, dst); },
      [&padded, offsets](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
        pack_windows(padded.buffer.data(), offsets, k0, kc, n0, nc, dst);
      },
      0.0f, wide.data(), np);
#pragma omp parallel for if (m * n > (1 << 15))
  for (int64_t i = 0; i < m; ++i) {
    const float add = bias ? bias[i] : 0.0f;
    for (int64_t u = 0; u < grid_h; ++u) {
      const float* src = wide.data() + i * np + u * padded.wp;
      float* dst = c + i * n + u * grid_w;
      for (int64_t v = 0; v < grid_w; ++v) dst[v] = src[v] + add;
    }
  }
}

void shifted_gemm(int64_t m, const float* a, const ShiftedOperand& b, float* c, const float* bias) {
  const PaddedOperand padded = pad_operand(b);
  window_gemm(m, a, padded, padded.offsets.data(), int64_t(b.rows.size()), b.grid_h, b.grid_w, c, bias);
}

// x [cg, h, w] split into its stride phases: plane (c, rh, rw) [hs, ws] holds
// x[c, i sh + rh, j sw + rw] (0 past the edge). A strided convolution is a stride-1 one over
// these planes: input row i sh - ph + a dh = sh (i + q) + rh with q = floor((a dh - ph) / sh).
Tensor<float> phase_split(const ConvGeometry& g, const float* x, int64_t hs, int64_t ws) {
  Tensor<float> out = Tensor<float>::empty({g.cg * g.sh * g.sw * hs * ws});
#pragma omp parallel for collapse(2) if (g.cg * hs * ws * g.sh * g.sw > (1 << 15))
  for (int64_t c = 0; c < g.cg; ++c)
    for (int64_t rh = 0; rh < g.sh; ++rh)
      for (int64_t rw = 0; rw < g.sw; ++rw) {
        float* plane = out.data() + ((c * g.sh + rh) * g.sw + rw) * hs * ws;
        for (int64_t i = 0; i < hs; ++i)
          for (int64_t j = 0; j < ws; ++j) {
            const int64_t y = i * g.sh + rh, xx = j * g.sw + rw;
            plane[i * ws + j] = y < g.h && xx < g.w ? x[(c * g.h + y) * g.w + xx] : 0.0f;
          }
      }
  return out;
}

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// The forward operand of one image's group: rows (c, a, b). `storage` keeps the phase planes
// alive for strided convolutions.
ShiftedOperand forward_operand(const ConvGeometry& g, const float* x, Tensor<float>& storage) {
  const bool strided = g.sh > 1 || g.sw > 1;
  const int64_t hs = (g.h + g.sh - 1) / g.sh, ws = (g.w + g.sw - 1) / g.sw;
  if (strided) storage = phase_split(g, x, hs, ws);
  ShiftedOperand op{strided ? storage.data() : x, {}, g.cg * g.sh * g.sw, hs, ws, g.ho, g.wo};
  op.rows.reserve(size_t(g.k()));
  for (int64_t c = 0; c < g.cg; ++c)
    for (int64_t a = 0; a < g.kh; ++a)
      for (int64_t b = 0; b < g.kw; ++b) {
        const int64_t ty = a * g.dh - g.ph, tx = b * g.dw - g.pw;
        const int64_t qy = floor_div(ty, g.sh), qx = floor_div(tx, g.sw);
        const int64_t rh = ty - qy * g.sh, rw = tx - qx * g.sw;
        op.rows.push_back({(c * g.sh + rh) * g.sw + rw, qy, qx});
      }
  return op;
}

// dst[p * NR + t] = rows[t][p] for t, p in [0, 8): an 8 x 8 transpose in registers.
__attribute__((target("avx2"))) void transpose_rows_8x8(const float* const* rows, int64_t p0, float* dst) {
  __m256 r[8];
  for (int t = 0; t < 8; ++t) r[t] = _mm256_loadu_ps(rows[t] + p0);
  const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]), t2 = _mm256_unpacklo_ps(r[2], r[3]),
               t3 = _mm256_unpackhi_ps(r[2], r[3]), t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]),
               t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
  const __m256 u0 = _mm256_shuffle_ps(t0, t2, 0x44), u1 = _mm256_shuffle_ps(t0, t2, 0xEE), u2 = _mm256_shuffle_ps(t1, t3, 0x44),
               u3 = _mm256_shuffle_ps(t1, t3, 0xEE), u4 = _mm256_shuffle_ps(t4, t6, 0x44), u5 = _mm256_shuffle_ps(t4, t6, 0xEE),
               u6 = _mm256_shuffle_ps(t5, t7, 0x44), u7 = _mm256_shuffle_ps(t5, t7, 0xEE);
  _mm256_storeu_ps(dst + 0 * NR, _mm256_permute2f128_ps(u0, u4, 0x20));
  _mm256_storeu_ps(dst + 1 * NR, _mm256_permute2f128_ps(u1, u5, 0x20));
  _mm256_storeu_ps(dst + 2 * NR, _mm256_permute2f128_ps(u2, u6, 0x20));
  _mm256_storeu_ps(dst + 3 * NR, _mm256_permute2f128_ps(u3, u7, 0x20));
  _mm256_storeu_ps(dst + 4 * NR, _mm256_permute2f128_ps(u0, u4, 0x31));
  _mm256_storeu_ps(dst + 5 * NR, _mm256_permute2f128_ps(u1, u5, 0x31));
  _mm256_storeu_ps(dst + 6 * NR, _mm256_permute2f128_ps(u2, u6, 0x31));
  _mm256_storeu_ps(dst + 7 * NR, _mm256_permute2f128_ps(u3, u7, 0x31));
}

// B panels of col^T for the weight gradient: reduction (padded-grid position) rows [k0, k0 + kc),
// kernel-row columns [n0, n0 + nc), from the padded windows: B[q, r] = base[offsets[r] + q].
void pack_windows_transposed(const float* base, const int64_t* offsets, int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
  for (int64_t jj = 0; jj < nc; jj += NR) {
    const int64_t cols = std::min(NR, nc - jj);
    float* panel = dst + (jj / NR) * kc * NR;
    int64_t t = 0;
    for (; t + 8 <= cols; t += 8) {
      const float* rows[8];
      for (int u = 0; u < 8; ++u) rows[u] = base + offsets[n0 + jj + t + u] + k0;
      int64_t p = 0;
      for (; p + 8 <= kc; p += 8) transpose_rows_8x8(rows, p, panel + p * NR + t);
      for (; p < kc; ++p)
        for (int u = 0; u < 8; ++u) panel[p * NR + t + u] = rows[u][p];
    }
    for (; t < cols; ++t) {
      const float* row = base + offsets[n0 + jj + t] + k0;
      for (int64_t p = 0; p < kc; ++p) panel[p * NR + t] = row[p];
    }
    for (; t < NR; ++t)
      for (int64_t p = 0; p < kc; ++p) panel[p * NR + t] = 0.0f;
  }
}

// dW[fg, K] = beta dW + dY[fg, pixels] col^T, for one image's group. Over the padded grid of the
// forward operand: dY is widened to the padded width with zeros, so the extra columns add nothing.
void weight_gradient(const ConvGeometry& g, const float* x, const float* dy, float beta, float* dw, Tensor<float>& phases) {
  const ShiftedOperand op = forward_operand(g, x, phases);
  const PaddedOperand padded = pad_operand(op);
  const int64_t wp = padded.wp, np = g.ho * wp, K = g.k();
  Tensor<float> dy_wide = Tensor<float>::empty({g.fg * np});  // [fg, ho, wp]
#pragma omp parallel for if (g.fg * np > (1 << 15))
  for (int64_t f = 0; f < g.fg; ++f)
    for (int64_t u = 0; u < g.ho; ++u) {
      float* row = dy_wide.data() + f * np + u * wp;
      std::memcpy(row, dy + (f * g.ho + u) * g.wo, size_t(g.wo) * sizeof(float));
      std::memset(row + g.wo, 0, size_t(wp - g.wo) * sizeof(float));
    }
  const float* a = dy_wide.data();
  sgemm_driver(
      g.fg, K, np, 1.0f,
      [=](int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) { gemm_pack_a_rowmajor(a, np, false, m0, mc, k0, kc, dst); },
      [&padded](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
        pack_windows_transposed(padded.buffer.data(), padded.offsets.data(), k0, kc, n0, nc, dst);
      },
      beta, dw, K);
}

// Kernel taps a that reach input coordinates ≡ phase (mod stride), with the output offset
// delta such that output index = input index / stride + delta within the phase grid.
struct Tap {
  int64_t index, delta;
};
std::vector<Tap> phase_taps(int64_t phase, int64_t stride, int64_t pad, int64_t dil, int64_t k) {
  std::vector<Tap> taps;
  for (int64_t a = 0; a < k; ++a) {
    const int64_t num = phase + pad - a * dil;  // = stride * (out - in_grid_index)
    if (((num % stride) + stride) % stride == 0) taps.push_back({a, num >= 0 ? num / stride : -((-num) / stride)});
  }
  return taps;
}

// dx (one image's group, [cg, h, w]) = the transposed convolution of dy, one stride phase at a
// time: input pixels (ph + sh u, pw + sw v) receive only the taps aligned with them, which makes
// each phase a stride-1 shifted GEMM over dY with M = cg, K = fg x taps.
void input_gradient(const ConvGeometry& g, const float* w, const float* dy, float* dx) {
  struct Phase {
    int64_t rh, rw, gu, gv, row_begin, k;
    size_t a_begin;
  };
  // Every phase's rows go into one operand over dY, padded once for all of them.
  ShiftedOperand all{dy, {}, g.fg, g.ho, g.wo, 0, 0};
  std::vector<Phase> phases;
  std::vector<float> a_all;
  for (int64_t rh = 0; rh < std::min(g.sh, g.h); ++rh)
    for (int64_t rw = 0; rw < std::min(g.sw, g.w); ++rw) {
      const std::vector<Tap> ta = phase_taps(rh, g.sh, g.ph, g.dh, g.kh), tb = phase_taps(rw, g.sw, g.pw, g.dw, g.kw);
      if (ta.empty() || tb.empty()) continue;  // no tap reaches this phase: its gradient stays 0
      Phase ph{rh,
               rw,
               (g.h - rh + g.sh - 1) / g.sh,
               (g.w - rw + g.sw - 1) / g.sw,
               int64_t(all.rows.size()),
               g.fg * int64_t(ta.size() * tb.size()),
               a_all.size()};
      std::vector<KernelOffset> taps;  // (f, a, b) of each row
      for (int64_t f = 0; f < g.fg; ++f)
        for (const Tap& ya : ta)
          for (const Tap& xb : tb) {
            all.rows.push_back({f, ya.delta, xb.delta});
            taps.push_back({f, ya.index, xb.index});
          }
      a_all.resize(a_all.size() + size_t(g.cg * ph.k));
      float* a = a_all.data() + ph.a_begin;  // [cg, k]: a[c, r] = W[f_r, c, a_r, b_r]
#pragma omp parallel for if (g.cg * ph.k > (1 << 14))
      for (int64_t c = 0; c < g.cg; ++c)
        for (int64_t r = 0; r < ph.k; ++r) {
          const KernelOffset& t = taps[size_t(r)];
          a[c * ph.k + r] = w[((t.c * g.cg + c) * g.kh + t.a) * g.kw + t.b];
        }
      all.grid_h = std::max(all.grid_h, ph.gu), all.grid_w = std::max(all.grid_w, ph.gv);
      phases.push_back(ph);
    }
  const bool whole = phases.size() == 1 && phases[0].gu == g.h && phases[0].gv == g.w;
  if (!whole) std::memset(dx, 0, size_t(g.cg * g.h * g.w) * sizeof(float));
  if (phases.empty()) return;
  const PaddedOperand padded = pad_operand(all);
  Tensor<float> phase_out;  // from the tensor cache: several MiB for a large strided layer
  for (const Phase& ph : phases) {
    const float* a = a_all.data() + ph.a_begin;
    const int64_t* offsets = padded.offsets.data() + ph.row_begin;
    if (whole) {  // stride 1: the phase is the whole image
      window_gemm(g.cg, a, padded, offsets, ph.k, ph.gu, ph.gv, dx, nullptr);
      continue;
    }
    if (phase_out.numel() < g.cg * ph.gu * ph.gv) phase_out = Tensor<float>::empty({g.cg * ph.gu * ph.gv});
    window_gemm(g.cg, a, padded, offsets, ph.k, ph.gu, ph.gv, phase_out.data(), nullptr);
#pragma omp parallel for if (g.cg * ph.gu * ph.gv > (1 << 15))
    for (int64_t c = 0; c < g.cg; ++c)
      for (int64_t u = 0; u < ph.gu; ++u) {
        const float* src = phase_out.data() + (c * ph.gu + u) * ph.gv;
        float* row = dx + (c * g.h + ph.rh + u * g.sh) * g.w + ph.rw;
        for (int64_t v = 0; v < ph.gv; ++v) row[v * g.sw] = src[v];
      }
  }
}

}  // namespace

bool conv2d_f32_fast_available() { return sgemm_kernel_available(); }

void conv2d_forward_f32(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  const int64_t K = g.k(), P = g.p();
  ConvGeometry one = g;  // a single group's view: cg input planes, fg filters
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  Tensor<float> phases;
  for (int64_t n = 0; n < g.n; ++n)
    for (int64_t gr = 0; gr < g.groups; ++gr)
      shifted_gemm(g.fg, w + gr * g.fg * K, forward_operand(one, x + (n * g.c + gr * g.cg) * g.h * g.w, phases),
                   y + (n * g.f + gr * g.fg) * P, bias ? bias + gr * g.fg : nullptr);
}

void conv2d_backward_f32(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw, float* dbias) {
  const int64_t K = g.k(), P = g.p();
  ConvGeometry one = g;
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  if (dw) {
    Tensor<float> phases;
    for (int64_t gr = 0; gr < g.groups; ++gr)
      for (int64_t n = 0; n < g.n; ++n)
        weight_gradient(one, x + (n * g.c + gr * g.cg) * g.h * g.w, dy + (n * g.f + gr * g.fg) * P, n == 0 ? 0.0f : 1.0f,
                        dw + gr * g.fg * K, phases);
  }
  if (dx) {
    for (int64_t n = 0; n < g.n; ++n)
      for (int64_t gr = 0; gr < g.groups; ++gr)
        input_gradient(one, w + gr * g.fg * K, dy + (n * g.f + gr * g.fg) * P, dx + (n * g.c + gr * g.cg) * g.h * g.w);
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
