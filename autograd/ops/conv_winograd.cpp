// Winograd F(2x2, 3x3) convolutions for the float fast path: the forward, dX and dW of a 3x3,
// stride-1 convolution in 2.25x fewer multiplications than the direct GEMMs of conv_f32.cpp.
//
// Note [Winograd convolution]
//   (Lavin & Gray, "Fast Algorithms for Convolutional Neural Networks", 2016.) The output is cut
//   into 2x2 tiles; tile t reads a 4x4 input patch d_t (zero outside the image) and
//     y_t = A^T [ (G k G^T) (.) (B^T d_t B) ] A        (.) elementwise over the 16 positions e
//   with B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1], G = [1 0 0; .5 .5 .5; .5 -.5 .5; 0 0 1],
//   A^T = [1 1 1 0; 0 1 -1 -1]. Summed over channels, position e is a GEMM:
//     M_e[t, o] = sum_i V_e[t, i] U_e[i, o],   V = B^T d B (per input channel i), U = G k G^T
//   16 GEMMs of K = the input channels instead of one of K = 9 x the channels.
//   - forward: k = W; dX: the same correlation over dY with k[c, f] = W[f, c] rotated by 180
//     degrees and padding 2 - p (the transposed convolution at stride 1).
//   - dW: by the chain rule through the same identity, dL/dk = G^T [ sum_t (A dY_t A^T) (.) V_t ] G,
//     so position e is the GEMM Mw_e[f, c] = sum_t Z_e[t, f] V_e[t, c] with Z = A dY A^T, reduced
//     over the tiles in a fixed order of blocks.
//   Tiles go in blocks (kTilesPerBlock) so a block's V and M stay in L2; the transforms are
//   vectorised over 16 channels of the NHWC pixels. The forward and dX split the blocks over
//   threads; dW splits the 16 positions (two units of two rows of the 4x4) over threads, each
//   summing all tiles in order: no result depends on the thread count. The arithmetic differs
//   from the direct GEMMs in its last bits; against double its float error was below the direct
//   path's on most tested shapes and at most 1.3x it (its sums are shorter: K = C, then 16 terms,
//   against K = 9 C), tests/autograd/test_winograd.cpp. PNP_CONV=direct turns this path off.
#include <immintrin.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <string>

#include "autograd/gemm_kernel.h"
#include "autograd/ops/channels_last.h"
#include "autograd/ops/conv_kernels.h"
#include "autograd/tensor.h"

namespace pnp {

namespace {

constexpr int64_t NR = kGemmNR;
constexpr int64_t kTilesPerBlock = 32;     // forward and dX: V and M of a block, 16 x 32 x 128 floats each at 128 channels
constexpr int64_t kTilesPerBlockDw = 128;  // dW: K of each block's GEMMs
// dW's unit of work: rows of the 4x4 positions, each unit reading every tile once (2: one unit
// a thread on two cores, each patch loaded twice in all).
constexpr int kRowsPerUnit = 2;

bool winograd_enabled_by_default() {
  const char* env = std::getenv("PNP_CONV");
  return !(env && std::string(env) == "direct");
}
bool winograd_enabled = winograd_enabled_by_default();

// One image's tiles over an out_h x out_w output, read from an NHWC input [h, w, c] whose tile
// (ty, tx) patch starts at input pixel (2 ty - pad_h, 2 tx - pad_w).
struct TileGrid {
  int64_t h, w, c, pad_h, pad_w, out_h, out_w, th, tw;
  TileGrid(int64_t h_, int64_t w_, int64_t c_, int64_t pad_h_, int64_t pad_w_, int64_t out_h_, int64_t out_w_)
      : h(h_), w(w_), c(c_), pad_h(pad_h_), pad_w(pad_w_), out_h(out_h_), out_w(out_w_), th((out_h_ + 1) / 2), tw((out_w_ + 1) / 2) {}
  int64_t tiles() const { return th * tw; }
  bool interior(int64_t ty, int64_t tx) const {
    const int64_t y0 = 2 * ty - pad_h, x0 = 2 * tx - pad_w;
    return y0 >= 0 && y0 + 4 <= h && x0 >= 0 && x0 + 4 <= w;
  }
};

// d[r][s] = the 16 channels from c0 of input pixel (y0 + r, x0 + s), 0 outside the image.
template <bool kBorder>
__attribute__((target("avx512f"))) inline void load_patch_t(const float* x, const TileGrid& g, int64_t ty, int64_t tx, int64_t c0,
                                                            __m512 d[4][4]) {
  const int64_t y0 = 2 * ty - g.pad_h, x0 = 2 * tx - g.pad_w;
  for (int r = 0; r < 4; ++r)
    for (int s = 0; s < 4; ++s) {
      const int64_t yy = y0 + r, xx = x0 + s;
      if (kBorder && (yy < 0 || yy >= g.h || xx < 0 || xx >= g.w))
        d[r][s] = _mm512_setzero_ps();
      else
        d[r][s] = _mm512_loadu_ps(x + (yy * g.w + xx) * g.c + c0);
    }
}

// The same, without bounds checks for a tile whose patch lies inside the image.
__attribute__((target("avx512f"))) inline void load_patch(const float* x, const TileGrid& g, int64_t ty, int64_t tx, int64_t c0,
                                                          bool interior, __m512 d[4][4]) {
  if (interior)
    load_patch_t<false>(x, g, ty, tx, c0, d);
  else
    load_patch_t<true>(x, g, ty, tx, c0, d);
}

// (B^T x)_i for a column x of four vectors, B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1].
__attribute__((target("avx512f"))) inline __m512 bt_times(const __m512 x[4], int i) {
  switch (i) {
    case 0:
      return _mm512_sub_ps(x[0], x[2]);
    case 1:
      return _mm512_add_ps(x[1], x[2]);
    case 2:
      return _mm512_sub_ps(x[2], x[1]);
    default:
      return _mm512_sub_ps(x[1], x[3]);
  }
}

// Row i of V = B^T d B: v[j] = V[i][j].
__attribute__((target("avx512f"))) inline void input_transform_row(const __m512 d[4][4], int i, __m512 v[4]) {
  __m512 t[4];  // row i of B^T d
  for (int s = 0; s < 4; ++s) {
    const __m512 column[4] = {d[0][s], d[1][s], d[2][s], d[3][s]};
    t[s] = bt_times(column, i);
  }
  for (int j = 0; j < 4; ++j) v[j] = bt_times(t, j);
}

// U_e[i, o] = (G k G^T)_e for kernel k[o][i] (3 x 3), packed as the GEMM's right operand:
// [16][ceil(out / 32)][in][32]. For dX (rotate) k[o = c][i = f] = W[f, c] rotated by 180 degrees.
Tensor<float> transform_weights(const float* w, int64_t f, int64_t c, bool rotate) {
  const int64_t out = rotate ? c : f, in = rotate ? f : c, panels = (out + NR - 1) / NR;
  Tensor<float> u = Tensor<float>::zeros({16 * panels * in * NR});
  float* dst = u.data();
  static const double G[4][3] = {{1, 0, 0}, {0.5, 0.5, 0.5}, {0.5, -0.5, 0.5}, {0, 0, 1}};
#pragma omp parallel for if (out * in > (1 << 12))
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i) {
      double k[3][3];
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          k[a][b] = rotate ? double(w[((i * c + o) * 3 + 2 - a) * 3 + 2 - b]) : double(w[((o * c + i) * 3 + a) * 3 + b]);
      double gk[4][3];  // G k
      for (int r = 0; r < 4; ++r)
        for (int b = 0; b < 3; ++b) gk[r][b] = G[r][0] * k[0][b] + G[r][1] * k[1][b] + G[r][2] * k[2][b];
      for (int r = 0; r < 4; ++r)
        for (int s = 0; s < 4; ++s) {
          const double value = gk[r][0] * G[s][0] + gk[r][1] * G[s][1] + gk[r][2] * G[s][2];
          dst[((((r * 4 + s) * panels) + o / NR) * in + i) * NR + o % NR] = float(value);
        }
    }
  return u;
}

// One block of tiles [t0, t0 + tb) of one image: y (NHWC [out_h, out_w, f]) = the correlation of
// x with the kernels packed in u, + bias. v: [16][tb][c], m: [16][tb][f] workspaces.
__attribute__((target("avx512f"))) void correlate_block(const float* x, const TileGrid& g, int64_t t0, int64_t tb, const float* u,
                                                        int64_t f, const float* bias, float* y, float* v, float* m,
                                                        const int64_t* offsets) {
  for (int64_t t = 0; t < tb; ++t) {
    const int64_t ty = (t0 + t) / g.tw, tx = (t0 + t) % g.tw;
    const bool interior = g.interior(ty, tx);
    for (int64_t c0 = 0; c0 < g.c; c0 += 16) {
      __m512 d[4][4];
      load_patch(x, g, ty, tx, c0, interior, d);
      for (int i = 0; i < 4; ++i) {
        __m512 row[4];
        input_transform_row(d, i, row);
        for (int j = 0; j < 4; ++j) _mm512_storeu_ps(v + ((i * 4 + j) * tb + t) * g.c + c0, row[j]);
      }
    }
  }
  const int64_t panels = (f + NR - 1) / NR;
  for (int64_t e = 0; e < 16; ++e) {
    const GemmAInPlace a{v + e * tb * g.c, g.c, offsets};
    sgemm_in_place_packed_b(tb, f, g.c, a, u + e * panels * g.c * NR, 0.0f, m + e * tb * f, f);
  }
  for (int64_t t = 0; t < tb; ++t) {
    const int64_t ty = (t0 + t) / g.tw, tx = (t0 + t) % g.tw;
    const int64_t rows = std::min<int64_t>(2, g.out_h - 2 * ty), cols = std::min<int64_t>(2, g.out_w - 2 * tx);
    for (int64_t f0 = 0; f0 < f; f0 += 16) {
      __m512 q[2][4];  // A^T M
      for (int j = 0; j < 4; ++j) {
        const __m512 m0 = _mm512_loadu_ps(m + ((0 * 4 + j) * tb + t) * f + f0), m1 = _mm512_loadu_ps(m + ((1 * 4 + j) * tb + t) * f + f0);
        const __m512 m2 = _mm512_loadu_ps(m + ((2 * 4 + j) * tb + t) * f + f0), m3 = _mm512_loadu_ps(m + ((3 * 4 + j) * tb + t) * f + f0);
        q[0][j] = _mm512_add_ps(_mm512_add_ps(m0, m1), m2);
        q[1][j] = _mm512_sub_ps(_mm512_sub_ps(m1, m2), m3);
      }
      const __m512 b = bias ? _mm512_loadu_ps(bias + f0) : _mm512_setzero_ps();
      for (int64_t a = 0; a < rows; ++a) {
        const __m512 out[2] = {_mm512_add_ps(_mm512_add_ps(_mm512_add_ps(q[a][0], q[a][1]), q[a][2]), b),
                               _mm512_add_ps(_mm512_sub_ps(_mm512_sub_ps(q[a][1], q[a][2]), q[a][3]), b)};
        for (int64_t s = 0; s < cols; ++s) _mm512_storeu_ps(y + ((2 * ty + a) * g.out_w + 2 * tx + s) * f + f0, out[s]);
      }
    }
  }
}

// y[n] (NHWC [out_h, out_w, f]) = the correlation of x[n] (NHWC [h, w, c]) with u's kernels, for
// n images, the blocks of every image split over the threads.
void correlate(const float* x, int64_t n, const TileGrid& g, const Tensor<float>& u, int64_t f, const float* bias, float* y) {
  const int64_t blocks = (g.tiles() + kTilesPerBlock - 1) / kTilesPerBlock;
  std::vector<int64_t> offsets(static_cast<size_t>(g.c));
  for (int64_t i = 0; i < g.c; ++i) offsets[size_t(i)] = i;
#pragma omp parallel
  {
    Tensor<float> v = Tensor<float>::empty({16 * kTilesPerBlock * g.c});  // [16][tb][c]
    Tensor<float> m = Tensor<float>::empty({16 * kTilesPerBlock * f});    // [16][tb][f]
#pragma omp for schedule(dynamic, 1)
    for (int64_t job = 0; job < n * blocks; ++job) {
      const int64_t image = job / blocks, t0 = (job % blocks) * kTilesPerBlock;
      correlate_block(x + image * g.h * g.w * g.c, g, t0, std::min(kTilesPerBlock, g.tiles() - t0), u.data(), f, bias,
                      y + image * g.out_h * g.out_w * f, v.data(), m.data(), offsets.data());
    }
  }
}

// (A x)_i for a column x of two vectors, A = [1 0; 1 1; 1 -1; 0 -1] (A^T's transpose).
__attribute__((target("avx512f"))) inline __m512 a_times(__m512 x0, __m512 x1, int i) {
  switch (i) {
    case 0:
      return x0;
    case 1:
      return _mm512_add_ps(x0, x1);
    case 2:
      return _mm512_sub_ps(x0, x1);
    default:
      return _mm512_sub_ps(_mm512_setzero_ps(), x1);
  }
}

// Row i of Z = A dY A^T for the 2x2 dY tile q (zero outside the output): z[j] = Z[i][j].
__attribute__((target("avx512f"))) inline void output_gradient_row(const __m512 q[2][2], int i, __m512 z[4]) {
  const __m512 r0 = a_times(q[0][0], q[1][0], i), r1 = a_times(q[0][1], q[1][1], i);  // row i of A dY
  for (int j = 0; j < 4; ++j) z[j] = a_times(r0, r1, j);
}

// Mw_e[f, c] (+)= sum over one block's tiles of Z_e[t, f] V_e[t, c] for the positions e = (i, j)
// of rows i in [i0, i0 + kRowsPerUnit), local index l = (i - i0) 4 + j. z: [l][tb][f]; vp:
// [l][ceil(c / 32)][tb][32] (the GEMM's packed B).
__attribute__((target("avx512f"))) void weight_gradient_block(const float* x, const float* dy, const TileGrid& g, int64_t f, int64_t t0,
                                                              int64_t tb, int i0, float beta, float* z, float* vp, float* mw,
                                                              const int64_t* offsets) {
  const int64_t c_panels = (g.c + NR - 1) / NR;
  for (int64_t t = 0; t < tb; ++t) {
    const int64_t ty = (t0 + t) / g.tw, tx = (t0 + t) % g.tw;
    const bool interior = g.interior(ty, tx);
    const int64_t rows = std::min<int64_t>(2, g.out_h - 2 * ty), cols = std::min<int64_t>(2, g.out_w - 2 * tx);
    for (int64_t f0 = 0; f0 < f; f0 += 16) {
      __m512 q[2][2];
      for (int64_t a = 0; a < 2; ++a)
        for (int64_t s = 0; s < 2; ++s)
          q[a][s] = a < rows && s < cols ? _mm512_loadu_ps(dy + ((2 * ty + a) * g.out_w + 2 * tx + s) * f + f0) : _mm512_setzero_ps();
      for (int i = 0; i < kRowsPerUnit; ++i) {
        __m512 row[4];
        output_gradient_row(q, i0 + i, row);
        for (int j = 0; j < 4; ++j) _mm512_storeu_ps(z + ((i * 4 + j) * tb + t) * f + f0, row[j]);
      }
    }
    for (int64_t c0 = 0; c0 < g.c; c0 += 16) {
      __m512 d[4][4];
      load_patch(x, g, ty, tx, c0, interior, d);
      for (int i = 0; i < kRowsPerUnit; ++i) {
        __m512 row[4];
        input_transform_row(d, i0 + i, row);
        for (int j = 0; j < 4; ++j) _mm512_store_ps(vp + (((i * 4 + j) * c_panels + c0 / NR) * tb + t) * NR + c0 % NR, row[j]);
      }
    }
  }
  if (g.c % NR != 0)  // the last panel's upper half: zeros, so its unstored columns stay finite
    for (int l = 0; l < 4 * kRowsPerUnit; ++l)
      for (int64_t t = 0; t < tb; ++t) _mm512_store_ps(vp + ((l * c_panels + c_panels - 1) * tb + t) * NR + 16, _mm512_setzero_ps());
  for (int l = 0; l < 4 * kRowsPerUnit; ++l) {
    GemmAInPlace a{z + l * tb * f, 1, offsets};  // A[f, t] = Z_e[t, f]: row f at z + f, column t at t f
    sgemm_in_place_packed_b(f, g.c, tb, a, vp + l * c_panels * tb * NR, beta, mw + (i0 * 4 + l) * f * g.c, g.c);
  }
}

// n images [c, hw] -> [hw, c] (the NCHW operands of conv2d go through the NHWC kernels on copies).
Tensor<float> to_nhwc(const float* src, int64_t n, int64_t c, int64_t hw) {
  Tensor<float> dst = Tensor<float>::empty({n * hw * c});  // [n, hw, c]
  transpose_images(src, n, c, hw, dst.data());
  return dst;
}

}  // namespace

void set_conv2d_winograd(bool enabled) { winograd_enabled = enabled; }

bool conv2d_winograd_applies(const ConvGeometry& g) {
  return winograd_enabled && sgemm_kernel_available() && g.n > 0 && g.kh == 3 && g.kw == 3 && g.sh == 1 && g.sw == 1 && g.dh == 1 &&
         g.dw == 1 && g.groups == 1 && g.c % 16 == 0 && g.f % 16 == 0 && g.c >= 32 && g.f >= 32 && g.ho >= 2 && g.wo >= 2 && g.h >= 2 &&
         g.w >= 2 && g.ho * g.wo >= 256;
}

namespace {

void forward_nhwc(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  const Tensor<float> u = transform_weights(w, g.f, g.c, false);
  correlate(x, g.n, TileGrid(g.h, g.w, g.c, g.ph, g.pw, g.ho, g.wo), u, g.f, bias, y);
}

void input_gradient_nhwc(const ConvGeometry& g, const float* w, const float* dy, float* dx) {
  const Tensor<float> u = transform_weights(w, g.f, g.c, true);
  correlate(dy, g.n, TileGrid(g.ho, g.wo, g.f, 2 - g.ph, 2 - g.pw, g.h, g.w), u, g.c, nullptr, dx);
}

void weight_gradient_nhwc(const ConvGeometry& g, const float* x, const float* dy, float* dw) {
  const TileGrid grid(g.h, g.w, g.c, g.ph, g.pw, g.ho, g.wo);
  const int64_t blocks = (grid.tiles() + kTilesPerBlockDw - 1) / kTilesPerBlockDw, c_panels = (g.c + NR - 1) / NR;
  Tensor<float> mw = Tensor<float>::empty({16 * g.f * g.c});  // [16][f][c]
  std::vector<int64_t> offsets(static_cast<size_t>(kTilesPerBlockDw));
  for (int64_t t = 0; t < kTilesPerBlockDw; ++t) offsets[size_t(t)] = t * g.f;
#pragma omp parallel
  {
    Tensor<float> z = Tensor<float>::empty({4 * kRowsPerUnit * kTilesPerBlockDw * g.f});             // [l][tb][f]
    Tensor<float> vp = Tensor<float>::empty({4 * kRowsPerUnit * c_panels * kTilesPerBlockDw * NR});  // [l][c panels][tb][32]
#pragma omp for schedule(dynamic, 1)
    for (int i0 = 0; i0 < 4; i0 += kRowsPerUnit)
      for (int64_t image = 0; image < g.n; ++image)
        for (int64_t b = 0; b < blocks; ++b) {
          const int64_t t0 = b * kTilesPerBlockDw;
          weight_gradient_block(x + image * g.h * g.w * g.c, dy + image * g.ho * g.wo * g.f, grid, g.f, t0,
                                std::min(kTilesPerBlockDw, grid.tiles() - t0), i0, image == 0 && b == 0 ? 0.0f : 1.0f, z.data(), vp.data(),
                                mw.data(), offsets.data());
        }
  }
  // dW[f, c] = G^T Mw[f, c] G
  static const float G[4][3] = {{1, 0, 0}, {0.5f, 0.5f, 0.5f}, {0.5f, -0.5f, 0.5f}, {0, 0, 1}};
  const float* m = mw.data();
  const int64_t fc = g.f * g.c;
#pragma omp parallel for if (fc > (1 << 12))
  for (int64_t k = 0; k < fc; ++k) {
    float gm[3][4];  // G^T Mw
    for (int a = 0; a < 3; ++a)
      for (int s = 0; s < 4; ++s)
        gm[a][s] =
            G[0][a] * m[(0 + s) * fc + k] + G[1][a] * m[(4 + s) * fc + k] + G[2][a] * m[(8 + s) * fc + k] + G[3][a] * m[(12 + s) * fc + k];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) dw[k * 9 + a * 3 + b] = gm[a][0] * G[0][b] + gm[a][1] * G[1][b] + gm[a][2] * G[2][b] + gm[a][3] * G[3][b];
  }
}

}  // namespace

void conv2d_winograd_forward(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y) {
  if (g.nhwc) return forward_nhwc(g, x, w, bias, y);
  const Tensor<float> xn = to_nhwc(x, g.n, g.c, g.h * g.w);            // [n, h, w, c]
  Tensor<float> yn = Tensor<float>::empty({g.n * g.ho * g.wo * g.f});  // [n, ho, wo, f]
  forward_nhwc(g, xn.data(), w, bias, yn.data());
  transpose_images(yn.data(), g.n, g.ho * g.wo, g.f, y);
}

void conv2d_winograd_backward(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw) {
  if (g.nhwc) {
    if (dw) weight_gradient_nhwc(g, x, dy, dw);
    if (dx) input_gradient_nhwc(g, w, dy, dx);
    return;
  }
  const Tensor<float> dyn = to_nhwc(dy, g.n, g.f, g.ho * g.wo);  // [n, ho, wo, f]
  if (dw) weight_gradient_nhwc(g, to_nhwc(x, g.n, g.c, g.h * g.w).data(), dyn.data(), dw);
  if (dx) {
    Tensor<float> dxn = Tensor<float>::empty({g.n * g.h * g.w * g.c});  // [n, h, w, c]
    input_gradient_nhwc(g, w, dyn.data(), dxn.data());
    transpose_images(dxn.data(), g.n, g.h * g.w, g.c, dx);
  }
}

}  // namespace pnp
