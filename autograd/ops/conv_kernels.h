// Internal to conv2d: the geometry of one convolution and the float fast path, which runs
// the convolution as implicit GEMMs through our packed SGEMM driver: the im2col panels are
// packed straight from the image inside the GEMM, so no column matrix is ever written.
//   forward:  Y[f, q] = sum_r W[f, r] col[r, q]            r = (c, a, b), q = output pixel
//   dW:       dW[f, r] += sum_q dY[f, q] col[r, q]          col^T panels: 8 x 8 register transposes
//                                                           of the padded windows of x
//   dX:       one GEMM per stride phase (input pixels congruent mod the stride): each phase is
//             a stride-1 correlation of dY with the taps that reach it, M = C, K = F x taps
// Stride-1 operands are first copied into a zero-padded buffer so that each GEMM row is one
// contiguous window (packing is a plain copy); strided ones are packed with masked gathers.
#pragma once

#include <cstdint>

namespace pnp {

struct ConvGeometry {
  int64_t n, c, h, w;  // input
  int64_t f, kh, kw;   // filters
  int64_t ho, wo;      // output
  int64_t sh, sw, ph, pw, dh, dw, groups;
  int64_t cg, fg;                             // channels and filters per group
  int64_t k() const { return cg * kh * kw; }  // GEMM reduction size
  int64_t p() const { return ho * wo; }       // output pixels per image
};

// True when the float fast path can run (our AVX-512 SGEMM kernel is in use).
bool conv2d_f32_fast_available();
void conv2d_forward_f32(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y);
// Any of dx, dw, dbias may be null (not needed). Overwrites what it writes.
void conv2d_backward_f32(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw, float* dbias);

}  // namespace pnp
