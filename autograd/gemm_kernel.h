// Our single-precision GEMM: a packed, blocked driver (BLIS loop order) around an AVX-512
// 8 x 32 micro-kernel, with pluggable packing so that conv2d can pack im2col panels straight
// from the image without ever materialising the column matrix. See Note [GEMM kernel].
//
// Packed layouts (zero-padded at the edges):
//   A panel: for each micro-panel of kGemmMR rows, for each k: kGemmMR values  -> [mc/MR][kc][MR]
//   B panel: for each micro-panel of kGemmNR cols, for each k: kGemmNR values  -> [nc/NR][kc][NR]
#pragma once

#include <cstdint>
#include <functional>

namespace pnp {

constexpr int64_t kGemmMR = 8;
constexpr int64_t kGemmNR = 32;

// True when the CPU has AVX-512F and PNP_GEMM is not set to "eigen".
bool sgemm_kernel_available();

// Packs rows [m0, m0 + mc) and reduction indices [k0, k0 + kc) of the left operand.
using GemmPackA = std::function<void(int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst)>;
// Packs reduction indices [k0, k0 + kc) and columns [n0, n0 + nc) of the right operand.
using GemmPackB = std::function<void(int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst)>;

// C[m, n] (row-major, ldc) = alpha * sum_k A[m, k] B[k, n] + beta * C. Runs on the OpenMP
// pool, splitting the larger of M and N; the packers must be safe to call concurrently.
void sgemm_driver(int64_t m, int64_t n, int64_t k, float alpha, const GemmPackA& pack_a, const GemmPackB& pack_b, float beta, float* c,
                  int64_t ldc);

// A left operand read where it lies, without packing: A[i, p] = row(i)[offsets[p]], row(i) =
// base + i * stride by default (conv2d's NHWC operands, conv_f32.cpp: for the forward and dX
// row i an output pixel and p a (channel, tap) pair; for dW row i a (tap, channel) pair through
// row_offsets and p a pixel). Rows past m - 1 read row m - 1 (never stored). K is cut into
// blocks of block_k (below): with the default, 4096 instead of the packed driver's 256, the sums
// differ from the packed driver's in their last bits.
struct GemmAInPlace {
  const float* base = nullptr;
  int64_t stride = 0;
  const int64_t* offsets = nullptr;  // [k]
  // With row_length > 0, row i lies at (i / row_length) row_pitch + i % row_length instead of i
  // (an image's pixels on a padded grid, the padding columns skipped).
  int64_t row_length = 0, row_pitch = 0;
  // Set: row i starts at base + row_offsets[i] instead (stride and row_length unused).
  const int64_t* row_offsets = nullptr;  // [m]
  // Set: C's row i starts at c + c_row_offsets[i] instead of c + i ldc (a stride phase's pixels
  // written where they lie in dX; sgemm_driver only).
  const int64_t* c_row_offsets = nullptr;  // [m]
  // K is cut into blocks of this many (0: 4096, for a small K read in one block; a long K
  // whose B micro-panel must stay in L1 wants 256, the packed driver's block).
  int64_t block_k = 0;
};
void sgemm_driver(int64_t m, int64_t n, int64_t k, float alpha, const GemmAInPlace& a, const GemmPackB& pack_b, float beta, float* c,
                  int64_t ldc);

// One thread's C[m, n] = A B + beta C (beta 0 never reads C) with A read in place and B packed
// whole, [ceil(n / kGemmNR)][k][kGemmNR] (64-byte aligned, zero past n), k summed in one block:
// the small GEMMs of the Winograd convolutions (conv_winograd.cpp), whose callers split the work
// over threads. Needs sgemm_kernel_available().
void sgemm_in_place_packed_b(int64_t m, int64_t n, int64_t k, const GemmAInPlace& a, const float* packed_b, float beta, float* c,
                             int64_t ldc);

// The usual row-major GEMM through the driver: C = alpha op(A) op(B) + beta C.
void sgemm_packed(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda, const float* b,
                  int64_t ldb, float beta, float* c, int64_t ldc);

// dst[j * ld_dst + i] = src[i * ld + j] (+ add[j] when add is given) for i, j in [0, 8): an
// 8 x 8 transpose in AVX2 registers (needs AVX2; the SGEMM kernel's machines have it).
void transpose_8x8(const float* src, int64_t ld, float* dst, int64_t ld_dst, const float* add);

// Standard packers for a row-major matrix X (leading dimension ld), optionally transposed.
void gemm_pack_a_rowmajor(const float* a, int64_t lda, bool trans, int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst);
void gemm_pack_b_rowmajor(const float* b, int64_t ldb, bool trans, int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst);

}  // namespace pnp
