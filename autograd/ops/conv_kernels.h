// Internal to conv2d: the geometry of one convolution and the float fast path, which runs the
// convolution as implicit GEMMs through our SGEMM driver over zero-padded NHWC copies of the
// operands (Note [NHWC convolution] in conv_f32.cpp):
//   forward:  Y^T[p, f] = sum_r X[q(p) + shift(r), c_r] W[f, r]  r = (c, a, b), p = output pixel, q(p) its padded-grid index
//   dX:       one GEMM per stride phase (input pixels congruent mod the stride), a stride-1
//             correlation of dY with the taps that reach it: M = the phase's pixels, K = F x taps
//   dW:       dW^T[(t, c), f] += sum_q X[q + shift(t), c] dY[f, q]
// Each reads its shifted operand in place (no im2col matrix, packed or not). With nhwc the
// operands and results are channels-last: no layout copy but the zero-padded one.
#pragma once

#include <cstdint>

namespace pnp {

struct ConvGeometry {
  int64_t n, c, h, w;  // input
  int64_t f, kh, kw;   // filters
  int64_t ho, wo;      // output
  int64_t sh, sw, ph, pw, dh, dw, groups;
  int64_t cg, fg;                             // channels and filters per group
  bool nhwc = false;                          // x [N, H, W, C], y [N, HO, WO, F] (groups == 1 only)
  int64_t k() const { return cg * kh * kw; }  // GEMM reduction size
  int64_t p() const { return ho * wo; }       // output pixels per image
};

// True when the float fast path can run (our AVX-512 SGEMM kernel is in use).
bool conv2d_f32_fast_available();
void conv2d_forward_f32(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y);
// Any of dx, dw, dbias may be null (not needed). Overwrites what it writes.
void conv2d_backward_f32(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw, float* dbias);

// Winograd F(2x2, 3x3) (conv_winograd.cpp, Note [Winograd convolution]) for a 3x3 convolution at
// stride 1, dilation 1, one group, channels and filters multiples of 16 (>= 32) and at least 256
// output pixels, when our SGEMM kernel is in use and it is not turned off (set_conv2d_winograd,
// or PNP_CONV=direct in the environment). conv2d_forward_f32 and conv2d_backward_f32 take it
// where it applies; the backward's dbias stays theirs.
bool conv2d_winograd_applies(const ConvGeometry& g);
void set_conv2d_winograd(bool enabled);
void conv2d_winograd_forward(const ConvGeometry& g, const float* x, const float* w, const float* bias, float* y);
void conv2d_winograd_backward(const ConvGeometry& g, const float* x, const float* w, const float* dy, float* dx, float* dw);

}  // namespace pnp
