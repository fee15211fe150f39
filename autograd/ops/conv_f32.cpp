// The float fast path of conv2d: implicit GEMMs over zero-padded NHWC copies of the operands,
// through the SGEMM driver; see conv_kernels.h and Note [NHWC convolution]. The double path
// (conv.cpp) is the plain im2col + GEMM one, and the tests compare the two.
//
// Note [NHWC convolution]
//   Each operand (x for the forward and dW, dY for dX and dW) is copied once into a zero-padded
//   NHWC buffer, one plane per stride phase (channels-last tensors, conv2d_nhwc: an NHWC operand
//   that needs no padding, a 1x1 stride-1 input, is read where it lies, and dW packs NHWC dY
//   straight from the tensor), in which a kernel tap is a constant shift: output
//   pixel (u, v), at q = u wp + v on the padded grid, reads buffer pixel q + pixel_offset(tap).
//   Then every product is a GEMM whose left operand is read where it lies (GemmAInPlace), so no
//   im2col matrix is ever formed or packed; only the right operand (weights, or dY's pixels for
//   dW) is packed:
//     forward  Y^T[p, f]      = sum_r X[q(p) + shift(r), c_r] W[f, r]          p = output pixel, r = (c, a, b)
//     dX^T     [p, c]         = sum_r dY[q(p) + shift(r), f_r] W[f_r, c, a_r, b_r]   per stride phase, r = (f, a, b)
//     dW^T     [(t, c), f]    = sum_q X[q + shift(t), c] dY[f, q]              t = (a, b), q = output pixel
//   An NHWC x at stride > 1 is padded at full resolution instead of split (one copy a row, not a
//   pixel; forward_operand), with the same products in the same order. The forward and dX sum r
//   in one block (GemmAInPlace's default block_k, 4096), so their last bits differ from the NCHW
//   kernels this replaced (which summed in blocks of 256); dW sums q in blocks of 256 (over the
//   output pixels since 2026-12-24, over the padded grid before: other last bits). The bias
//   gradient is summed in vectorised blocks (other last bits too). Results do not depend on the
//   thread count (the split never cuts a reduction). 3x3 stride-1 convolutions large enough run
//   Winograd instead (conv_winograd.cpp).
#include <immintrin.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "autograd/gemm_kernel.h"
#include "autograd/ops/block_sums.h"
#include "autograd/ops/conv_kernels.h"
#include "autograd/tensor.h"

namespace pnp {

namespace {

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// One tap of a shifted operand: output grid pixel (u, v) reads pixel (u + dy, v + dx) of stride
// phase `phase`.
struct TapShift {
  int64_t phase, dy, dx;
};

// A zero-padded NHWC copy of a [channels, src_h, src_w] image (NCHW planes, or one NHWC image
// when src_nhwc), split into stride phases: phase (rh, rw) = rh sw + rw is a plane of hp x wp
// pixels whose pixel (y, x) holds src[c, (y - top) sh + rh, (x - left) sw + rw] (0 outside the
// source) at ((phase hp + y) wp + x) channels + c.
struct NhwcOperand {
  Tensor<float> buffer;         // [phases hp wp, channels]
  const float* view = nullptr;  // instead of buffer: an NHWC source already laid out so (no padding, one phase)
  int64_t hp = 0, wp = 0, top = 0, left = 0;
  int64_t pixel_offset(const TapShift& t) const { return t.phase * hp * wp + (t.dy + top) * wp + (t.dx + left); }
  const float* data() const { return view ? view : buffer.data(); }
};

// dst[i] = src[2 i] for i in [0, 8) (reads src[0, 15) only).
__attribute__((target("avx2"))) void take_even_8(const float* src, float* dst) {
  const __m256 lo = _mm256_loadu_ps(src);
  const __m256 hi = _mm256_maskload_ps(src + 8, _mm256_setr_epi32(-1, -1, -1, -1, -1, -1, -1, 0));
  const __m256 mixed = _mm256_shuffle_ps(lo, hi, 0x88);  // lo0 lo2 hi0 hi2 | lo4 lo6 hi4 hi6
  _mm256_store_ps(dst, _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(mixed), 0xD8)));
}

// The padded copy for taps read over a grid_h x grid_w output grid (every in-place read stays
// inside its plane: rows past the last output pixel are clamped to it).
NhwcOperand nhwc_operand(const float* src, bool src_nhwc, int64_t channels, int64_t src_h, int64_t src_w, int64_t sh, int64_t sw,
                         const std::vector<TapShift>& taps, int64_t grid_h, int64_t grid_w) {
  int64_t dy_min = 0, dy_max = 0, dx_min = 0, dx_max = 0;
  for (const TapShift& t : taps) {
    dy_min = std::min(dy_min, t.dy), dy_max = std::max(dy_max, t.dy);
    dx_min = std::min(dx_min, t.dx), dx_max = std::max(dx_max, t.dx);
  }
  const int64_t hs = (src_h + sh - 1) / sh, ws = (src_w + sw - 1) / sw;  // a phase's extent
  NhwcOperand op;
  op.top = -dy_min, op.left = -dx_min;
  op.hp = std::max(hs, grid_h + dy_max) + op.top;
  op.wp = std::max(std::max(ws, grid_w + dx_max) + op.left, grid_w);
  const bool one_tap = dy_min == 0 && dy_max == 0 && dx_min == 0 && dx_max == 0;
  if (src_nhwc && one_tap && sh == 1 && sw == 1 && op.hp == src_h && op.wp == src_w) {
    // One tap at no shift inside the image (a 1x1 convolution without padding, at any stride on
    // the full-resolution grid, or dY itself): the padded copy would equal the source, and no
    // read runs past it (hp, wp = the image, no padding columns; rows past the last are clamped).
    op.view = src;
    return op;
  }
  const int64_t phases = sh * sw, pixels = phases * op.hp * op.wp;
  op.buffer = Tensor<float>::empty({pixels * channels});
  float* dst = op.buffer.data();
  const int64_t rows = phases * op.hp;
#pragma omp parallel for if (pixels * channels > (1 << 15))
  for (int64_t row = 0; row < rows; ++row) {
    const int64_t phase = row / op.hp, y = row % op.hp, rh = phase / sw, rw = phase % sw;
    float* out = dst + row * op.wp * channels;
    const int64_t sy = (y - op.top) * sh + rh;
    if (y < op.top || y - op.top >= hs || sy >= src_h) {
      std::memset(out, 0, size_t(op.wp * channels) * sizeof(float));
      continue;
    }
    // Source columns (x - left) sw + rw for x in [x0, x1); zeros on either side.
    const int64_t x0 = op.left, x1 = std::max(x0, std::min(op.wp, op.left + (src_w - rw + sw - 1) / sw));
    std::memset(out, 0, size_t(x0 * channels) * sizeof(float));
    std::memset(out + x1 * channels, 0, size_t((op.wp - x1) * channels) * sizeof(float));
    if (src_nhwc) {  // whole pixels: one copy of the row at stride 1, a pixel at a time otherwise
      const float* px = src + (sy * src_w + rw) * channels;
      if (sw == 1) {
        std::memcpy(out + x0 * channels, px, size_t((x1 - x0) * channels) * sizeof(float));
      } else {
        for (int64_t x = x0; x < x1; ++x) std::memcpy(out + x * channels, px + (x - x0) * sw * channels, size_t(channels) * sizeof(float));
      }
      continue;
    }
    const float* in = src + sy * src_w + rw;  // in[c plane + (x - x0) sw] = the source of pixel x
    const int64_t plane = src_h * src_w;
    int64_t c_done = 0;
    if (sw <= 2) {  // 8 channels x 8 pixels per register transpose
      const int64_t c8 = channels / 8 * 8, x8 = x0 + (x1 - x0) / 8 * 8;
      for (int64_t c0 = 0; c0 < c8; c0 += 8) {
        for (int64_t x = x0; x < x8; x += 8) {
          if (sw == 1) {
            transpose_8x8(in + c0 * plane + (x - x0), plane, out + x * channels + c0, channels, nullptr);
          } else {
            alignas(32) float evens[8][8];  // every other value of 8 channels' source rows
            for (int c = 0; c < 8; ++c) take_even_8(in + (c0 + c) * plane + 2 * (x - x0), evens[c]);
            transpose_8x8(evens[0], 8, out + x * channels + c0, channels, nullptr);
          }
        }
        for (int64_t x = x8; x < x1; ++x)
          for (int64_t c = c0; c < c0 + 8; ++c) out[x * channels + c] = in[c * plane + (x - x0) * sw];
      }
      c_done = c8;
    }
    // The rest (and strided phases): 16 channels x 16 pixels at a time through a tile, rows
    // read every sw-th value, columns written contiguously.
    constexpr int64_t T = 16;
    for (int64_t c0 = c_done; c0 < channels; c0 += T) {
      const int64_t nc = std::min(T, channels - c0);
      for (int64_t xb = x0; xb < x1; xb += T) {
        const int64_t nx = std::min(T, x1 - xb);
        float tile[T][T];  // [c][x]
        for (int64_t c = 0; c < nc; ++c) {
          const float* line = in + (c0 + c) * plane + (xb - x0) * sw;
          for (int64_t x = 0; x < nx; ++x) tile[c][x] = line[x * sw];
        }
        for (int64_t x = 0; x < nx; ++x) {
          float* px = out + (xb + x) * channels + c0;
          for (int64_t c = 0; c < nc; ++c) px[c] = tile[c][x];
        }
      }
    }
  }
  return op;
}

// The forward taps of geometry g (one per kernel position a kw + b) over its stride phases: input
// row i sh - ph + a dh = sh (i + qy) + rh with qy = floor((a dh - ph) / sh).
std::vector<TapShift> forward_taps(const ConvGeometry& g) {
  std::vector<TapShift> taps;
  for (int64_t a = 0; a < g.kh; ++a)
    for (int64_t b = 0; b < g.kw; ++b) {
      const int64_t ty = a * g.dh - g.ph, tx = b * g.dw - g.pw;
      const int64_t qy = floor_div(ty, g.sh), qx = floor_div(tx, g.sw);
      taps.push_back({(ty - qy * g.sh) * g.sw + (tx - qx * g.sw), qy, qx});
    }
  return taps;
}

// B[k, n] = b[k * ldb + n] (a weight matrix laid out [K, N]).
GemmPackB pack_rows(const float* b, int64_t ldb) {
  return [=](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) { gemm_pack_b_rowmajor(b, ldb, false, k0, kc, n0, nc, dst); };
}

// y[f, u, v] = out[(u pitch + v) fg + f] + add_f (v < grid_w): the GEMM's NHWC result back to
// NCHW. `add` may be null (then + 0, as the earlier kernels added).
void gemm_rows_to_nchw(const float* out, int64_t fg, int64_t grid_h, int64_t grid_w, int64_t pitch, const float* add, float* y,
                       int64_t y_ld_u, int64_t y_ld_v, int64_t y_plane) {
  static const float zeros[8] = {0, 0, 0, 0, 0, 0, 0, 0};
#pragma omp parallel for if (fg * grid_h * grid_w > (1 << 15))
  for (int64_t u = 0; u < grid_h; ++u) {
    int64_t f_done = 0;
    if (y_ld_v == 1) {  // 8 pixels x 8 channels per register transpose
      const int64_t f8 = fg / 8 * 8, v8 = grid_w / 8 * 8;
      for (int64_t f0 = 0; f0 < f8; f0 += 8)
        for (int64_t v = 0; v < v8; v += 8)
          transpose_8x8(out + (u * pitch + v) * fg + f0, fg, y + f0 * y_plane + u * y_ld_u + v, y_plane, add ? add + f0 : zeros);
      for (int64_t f = 0; f < f8; ++f) {
        const float a = add ? add[f] : 0.0f;
        for (int64_t v = v8; v < grid_w; ++v) y[f * y_plane + u * y_ld_u + v] = out[(u * pitch + v) * fg + f] + a;
      }
      f_done = f8;
    }
    for (int64_t f = f_done; f < fg; ++f) {
      const float a = add ? add[f] : 0.0f;
      const float* src = out + u * pitch * fg + f;
      float* dst = y + f * y_plane + u * y_ld_u;
      for (int64_t v = 0; v < grid_w; ++v) dst[v * y_ld_v] = src[v * fg] + a;
    }
  }
}

// The forward operand x of geometry g and where output pixel p's rows start in it. An NCHW x, or
// NHWC x at stride 1, is the padded copy split into stride phases (forward_taps), pixel p = (u, v)
// at u wp + v of its phase grid. An NHWC x at a larger stride is padded at full resolution, one
// plane copied a row at a time (the phase split would copy a pixel at a time), and p starts at
// pixel (u sh) wp + v sw: the same values in the same order either way (the same bits).
struct ForwardOperand {
  NhwcOperand op;
  std::vector<TapShift> taps;         // [kh kw]
  std::vector<int64_t> pixel_starts;  // [ho wo] p's start (in floats) in op
};

ForwardOperand forward_operand(const ConvGeometry& g, const float* x) {
  ForwardOperand f;
  const bool full_resolution = g.nhwc && (g.sh > 1 || g.sw > 1);
  if (full_resolution) {
    for (int64_t a = 0; a < g.kh; ++a)
      for (int64_t b = 0; b < g.kw; ++b) f.taps.push_back({0, a * g.dh - g.ph, b * g.dw - g.pw});
    f.op = nhwc_operand(x, true, g.cg, g.h, g.w, 1, 1, f.taps, (g.ho - 1) * g.sh + 1, (g.wo - 1) * g.sw + 1);  // [hp, wp, cg]
  } else {
    f.taps = forward_taps(g);
    f.op = nhwc_operand(x, g.nhwc, g.cg, g.h, g.w, g.sh, g.sw, f.taps, g.ho, g.wo);  // [phases, hp, wp, cg]
  }
  const int64_t sh = full_resolution ? g.sh : 1, sw = full_resolution ? g.sw : 1;
  f.pixel_starts.resize(size_t(g.ho * g.wo));
  for (int64_t u = 0; u < g.ho; ++u)
    for (int64_t v = 0; v < g.wo; ++v) f.pixel_starts[size_t(u * g.wo + v)] = (u * sh * f.op.wp + v * sw) * g.cg;
  return f;
}

void forward_group(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  const ForwardOperand fo = forward_operand(g, x);
  const NhwcOperand& op = fo.op;
  const int64_t K = g.k(), taps_n = g.kh * g.kw, m = g.ho * g.wo;
  std::vector<int64_t> offsets(static_cast<size_t>(K));  // column r = (c, a, b)
  for (int64_t c = 0; c < g.cg; ++c)
    for (int64_t t = 0; t < taps_n; ++t) offsets[size_t(c * taps_n + t)] = op.pixel_offset(fo.taps[size_t(t)]) * g.cg + c;
  GemmAInPlace a{op.data(), 0, offsets.data()};
  a.row_offsets = fo.pixel_starts.data();
  const GemmPackB w_t = [=](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {  // B[r, f] = W[f, r]
    gemm_pack_b_rowmajor(w, K, true, k0, kc, n0, nc, dst);
  };
  if (g.nhwc) {  // the GEMM's rows are y's pixels; the bias added after, as the NCHW copy adds it
    sgemm_driver(m, g.fg, K, 1.0f, a, w_t, 0.0f, y, g.fg);
    if (bias) {
#pragma omp parallel for if (m * g.fg > (1 << 15))
      for (int64_t p = 0; p < m; ++p)
        for (int64_t f = 0; f < g.fg; ++f) y[p * g.fg + f] += bias[f];
    }
    return;
  }
  Tensor<float> out = Tensor<float>::empty({m * g.fg});  // [ho wo, fg]
  sgemm_driver(m, g.fg, K, 1.0f, a, w_t, 0.0f, out.data(), g.fg);
  gemm_rows_to_nchw(out.data(), g.fg, g.ho, g.wo, g.wo, bias, y, g.wo, 1, g.ho * g.wo);
}

// dW^T[(t, c), fg] = beta dW^T + sum_q X[q + shift(t), c] dY[f, q], for one image's group, over
// the output pixels q. Both operands are NHWC: A, row (t, c) = X's channel c at tap t, is read in
// place (column q at the forward's start of pixel q); B[q, f] = dY's pixel q.
void weight_gradient(const ConvGeometry& g, const float* x, const float* dy, float beta, float* dw_t) {
  const ForwardOperand fo = forward_operand(g, x);
  const NhwcOperand& op = fo.op;
  // B[q, f] = dY's pixel q: NHWC dY is read as a row-major matrix, NCHW dY copied so first.
  const NhwcOperand dy_n = g.nhwc ? NhwcOperand() : nhwc_operand(dy, false, g.fg, g.ho, g.wo, 1, 1, {TapShift{0, 0, 0}}, g.ho, g.wo);
  const int64_t np = g.ho * g.wo, K = g.k(), taps_n = g.kh * g.kw;
  std::vector<int64_t> row_offsets(static_cast<size_t>(K));  // A row (t, c); A column q at fo.pixel_starts[q]
  for (int64_t t = 0; t < taps_n; ++t)
    for (int64_t c = 0; c < g.cg; ++c) row_offsets[size_t(t * g.cg + c)] = op.pixel_offset(fo.taps[size_t(t)]) * g.cg + c;
  const GemmPackB pack_dy = pack_rows(g.nhwc ? dy : dy_n.data(), g.fg);
  GemmAInPlace a{op.data(), 0, fo.pixel_starts.data()};
  a.row_offsets = row_offsets.data();
  a.block_k = 256;  // the pixels in blocks of 256 (measured: 128 to 512 alike, 4096 slower; the A rows stride a pixel apart)
  sgemm_driver(K, g.fg, np, 1.0f, a, pack_dy, beta, dw_t, g.fg);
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
// time: input pixels (rh + sh u, rw + sw v) receive only the taps aligned with them, which makes
// each phase a stride-1 shifted GEMM over dY with M = the phase's pixels, K = fg x taps.
void input_gradient(const ConvGeometry& g, const float* w, const float* dy, float* dx) {
  struct Phase {
    int64_t rh, rw, gu, gv, row_begin, k;
    size_t w_begin;
    std::vector<int64_t> filter;  // f of each row
  };
  std::vector<TapShift> shifts;  // every phase's rows (f, a, b), read from one padded copy of dY
  std::vector<Phase> phases;
  std::vector<float> w_all;
  int64_t grid_h = 0, grid_w = 0;
  for (int64_t rh = 0; rh < std::min(g.sh, g.h); ++rh)
    for (int64_t rw = 0; rw < std::min(g.sw, g.w); ++rw) {
      const std::vector<Tap> ta = phase_taps(rh, g.sh, g.ph, g.dh, g.kh), tb = phase_taps(rw, g.sw, g.pw, g.dw, g.kw);
      if (ta.empty() || tb.empty()) continue;  // no tap reaches this phase: its gradient stays 0
      Phase ph{rh,
               rw,
               (g.h - rh + g.sh - 1) / g.sh,
               (g.w - rw + g.sw - 1) / g.sw,
               int64_t(shifts.size()),
               g.fg * int64_t(ta.size() * tb.size()),
               w_all.size(),
               {}};
      std::vector<std::pair<int64_t, int64_t>> kernel_positions;  // (a, b) of each row
      for (int64_t f = 0; f < g.fg; ++f)
        for (const Tap& ya : ta)
          for (const Tap& xb : tb) {
            shifts.push_back({0, ya.delta, xb.delta});
            ph.filter.push_back(f);
            kernel_positions.push_back({ya.index, xb.index});
          }
      w_all.resize(w_all.size() + size_t(g.cg * ph.k));
      float* wk = w_all.data() + ph.w_begin;  // [k, cg]: wk[r, c] = W[f_r, c, a_r, b_r]
#pragma omp parallel for if (g.cg * ph.k > (1 << 14))
      for (int64_t r = 0; r < ph.k; ++r) {
        const auto [a, b] = kernel_positions[size_t(r)];
        for (int64_t c = 0; c < g.cg; ++c) wk[r * g.cg + c] = w[((ph.filter[size_t(r)] * g.cg + c) * g.kh + a) * g.kw + b];
      }
      grid_h = std::max(grid_h, ph.gu), grid_w = std::max(grid_w, ph.gv);
      phases.push_back(std::move(ph));
    }
  const bool whole = phases.size() == 1 && phases[0].gu == g.h && phases[0].gv == g.w;
  // Each phase writes all its pixels; a phase no tap reaches (not in `phases`) stays 0.
  const bool every_phase = int64_t(phases.size()) == std::min(g.sh, g.h) * std::min(g.sw, g.w);
  if (!every_phase) std::memset(dx, 0, size_t(g.cg * g.h * g.w) * sizeof(float));
  if (phases.empty()) return;
  const NhwcOperand op = nhwc_operand(dy, g.nhwc, g.fg, g.ho, g.wo, 1, 1, shifts, grid_h, grid_w);  // [hp, wp, fg]
  Tensor<float> out;  // [gu gv, cg] of the largest phase, from the tensor cache
  for (const Phase& ph : phases) {
    std::vector<int64_t> offsets(static_cast<size_t>(ph.k));
    for (int64_t r = 0; r < ph.k; ++r) offsets[size_t(r)] = op.pixel_offset(shifts[size_t(ph.row_begin + r)]) * g.fg + ph.filter[size_t(r)];
    const int64_t m = ph.gu * ph.gv;
    const GemmAInPlace a{op.data(), g.fg, offsets.data(), ph.gv, op.wp};
    if (g.nhwc && whole) {  // the GEMM's rows are dx's pixels
      sgemm_driver(m, g.cg, ph.k, 1.0f, a, pack_rows(w_all.data() + ph.w_begin, g.cg), 0.0f, dx, g.cg);
      continue;
    }
    if (g.nhwc) {  // the phase's pixel (u, v) is dx's (rh + sh u, rw + sw v): the GEMM writes it there
      std::vector<int64_t> pixel_starts(static_cast<size_t>(m));
      for (int64_t u = 0; u < ph.gu; ++u)
        for (int64_t v = 0; v < ph.gv; ++v) pixel_starts[size_t(u * ph.gv + v)] = ((ph.rh + g.sh * u) * g.w + ph.rw + g.sw * v) * g.cg;
      GemmAInPlace scattered = a;
      scattered.c_row_offsets = pixel_starts.data();
      sgemm_driver(m, g.cg, ph.k, 1.0f, scattered, pack_rows(w_all.data() + ph.w_begin, g.cg), 0.0f, dx, g.cg);
      continue;
    }
    if (out.numel() < m * g.cg) out = Tensor<float>::empty({m * g.cg});
    sgemm_driver(m, g.cg, ph.k, 1.0f, a, pack_rows(w_all.data() + ph.w_begin, g.cg), 0.0f, out.data(), g.cg);
    gemm_rows_to_nchw(out.data(), g.cg, ph.gu, ph.gv, ph.gv, nullptr, dx + ph.rh * g.w + ph.rw, g.sh * g.w, g.sw, g.h * g.w);
  }
}

}  // namespace

bool conv2d_f32_fast_available() { return sgemm_kernel_available(); }

void conv2d_forward_f32(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  if (conv2d_winograd_applies(g)) return conv2d_winograd_forward(g, x, w, bias, y);
  const int64_t K = g.k(), P = g.p();
  ConvGeometry one = g;  // a single group's view: cg input planes, fg filters
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  for (int64_t n = 0; n < g.n; ++n)
    for (int64_t gr = 0; gr < g.groups; ++gr)
      forward_group(one, x + (n * g.c + gr * g.cg) * g.h * g.w, w + gr * g.fg * K, bias ? bias + gr * g.fg : nullptr,
                    y + (n * g.f + gr * g.fg) * P);
}

void conv2d_backward_f32(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw, float* dbias) {
  const int64_t K = g.k(), P = g.p(), taps_n = g.kh * g.kw;
  ConvGeometry one = g;
  one.c = g.cg, one.f = g.fg, one.groups = 1;
  const bool winograd = conv2d_winograd_applies(g);
  if (winograd && (dx || dw)) conv2d_winograd_backward(g, x, w, dy, dx, dw);
  if (dw && !winograd) {
    Tensor<float> dw_t = Tensor<float>::empty({K * g.fg});  // [(t, c), fg] of one group
    for (int64_t gr = 0; gr < g.groups; ++gr) {
      for (int64_t n = 0; n < g.n; ++n)
        weight_gradient(one, x + (n * g.c + gr * g.cg) * g.h * g.w, dy + (n * g.f + gr * g.fg) * P, n == 0 ? 0.0f : 1.0f, dw_t.data());
      float* dwg = dw + gr * g.fg * K;  // [fg, cg, kh, kw]
#pragma omp parallel for if (g.fg * K > (1 << 15))
      for (int64_t f = 0; f < g.fg; ++f)
        for (int64_t t = 0; t < taps_n; ++t)
          for (int64_t c = 0; c < g.cg; ++c) dwg[f * K + c * taps_n + t] = dw_t[(t * g.cg + c) * g.fg + f];
    }
  }
  if (dx && !winograd) {
    for (int64_t n = 0; n < g.n; ++n)
      for (int64_t gr = 0; gr < g.groups; ++gr)
        input_gradient(one, w + gr * g.fg * K, dy + (n * g.f + gr * g.fg) * P, dx + (n * g.c + gr * g.cg) * g.h * g.w);
  }
  if (dbias && g.nhwc) {  // dy [n P, f]: float sums over fixed chunks of pixels, vectorised over f, the chunks added in double in order
    constexpr int64_t PC = 1024;
    const int64_t rows = g.n * P, chunks = (rows + PC - 1) / PC;
    std::vector<double> part(static_cast<size_t>(chunks * g.f));
#pragma omp parallel if (g.f * rows > (1 << 16))
    {
      std::vector<float> acc(static_cast<size_t>(g.f));  // [f], one a thread
#pragma omp for
      for (int64_t ch = 0; ch < chunks; ++ch) {
        std::fill(acc.begin(), acc.end(), 0.0f);
        for (int64_t r = ch * PC; r < std::min(rows, (ch + 1) * PC); ++r) {
          const float* row = dy + r * g.f;
#pragma omp simd
          for (int64_t f = 0; f < g.f; ++f) acc[size_t(f)] += row[f];
        }
        for (int64_t f = 0; f < g.f; ++f) part[size_t(ch * g.f + f)] = double(acc[size_t(f)]);
      }
    }
    for (int64_t f = 0; f < g.f; ++f) {
      double total = 0;
      for (int64_t ch = 0; ch < chunks; ++ch) total += part[size_t(ch * g.f + f)];
      dbias[f] = float(total);
    }
  } else if (dbias) {
#pragma omp parallel for if (g.f * P > (1 << 16))
    for (int64_t f = 0; f < g.f; ++f) {
      double acc = 0;
      for (int64_t n = 0; n < g.n; ++n) acc += block_sum(dy + (n * g.f + f) * P, P);
      dbias[f] = float(acc);
    }
  }
}

}  // namespace pnp
