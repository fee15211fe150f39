// Fused neural-network ops; formulas in nn_ops.h.
#include "autograd/ops/nn_ops.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>

#include "autograd/error.h"
#include "autograd/ops/block_sums.h"
#include "autograd/ops/linalg.h"
#include "autograd/profiler.h"

namespace pnp {

template <class T>
Var<T> linear(const Var<T>& x, const Var<T>& weight, const Var<T>& bias) {
  PNP_PROFILE_OP("linear");
  PNP_CHECK(weight.dim() == 2, "linear: weight must be [out, in], got ", shape_str(weight.shape()));
  const int64_t out = weight.size(0), in = weight.size(1);
  PNP_CHECK(x.dim() >= 1 && x.size(-1) == in, "linear: input ", shape_str(x.shape()), " does not end in ", in, " features (weight ",
            shape_str(weight.shape()), ")");
  if (bias.defined()) PNP_CHECK(bias.shape() == Shape{out}, "linear: bias must be [", out, "], got ", shape_str(bias.shape()));
  const int64_t rows = x.numel() / in;
  Shape out_shape = x.shape();
  out_shape.back() = out;
  Tensor<T> y = Tensor<T>::empty(out_shape);
  gemm<T>(false, true, rows, out, in, T(1), x.value().data(), in, weight.value().data(), in, T(0), y.data(), out);
  if (bias.defined()) {
    const T* b = bias.value().data();
    T* py = y.data();
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t j = 0; j < out; ++j) py[r * out + j] += b[j];
  }
  Tensor<T> xv = weight.requires_grad() ? x.value() : Tensor<T>();
  Tensor<T> wv = x.requires_grad() ? weight.value() : Tensor<T>();
  Shape x_shape = x.shape(), w_shape = weight.shape();
  return record_op<T>("linear", std::move(y), {&x, &weight, bias.defined() ? &bias : nullptr},
                      [xv, wv, x_shape, w_shape, rows, in, out](const Tensor<T>& g, GradSink<T>& sink) {
                        if (sink.needs(0)) {
                          Tensor<T> dx = Tensor<T>::empty(x_shape);
                          gemm<T>(false, false, rows, in, out, T(1), g.data(), out, wv.data(), in, T(0), dx.data(), in);
                          sink.add(0, std::move(dx));
                        }
                        if (sink.needs(1)) {
                          Tensor<T> dw = Tensor<T>::empty(w_shape);
                          gemm<T>(true, false, out, in, rows, T(1), g.data(), out, xv.data(), in, T(0), dw.data(), in);
                          sink.add(1, std::move(dw));
                        }
                        if (sink.needs(2)) {
                          Tensor<T> db = Tensor<T>::zeros({out});
                          for (int64_t r = 0; r < rows; ++r)
                            for (int64_t j = 0; j < out; ++j) db[j] += g[r * out + j];
                          sink.add(2, std::move(db));
                        }
                      });
}

// exp in float without a call into libm, so the LSTM's loops over it vectorise: 2^n e^r with
// n = round(x / ln 2) and r = x - n ln 2 (ln 2 in two parts, n ln2_hi exact), e^r by its degree-6
// Taylor polynomial on |r| <= ln 2 / 2 (relative error < 2e-7, one or two ulps); x is clamped
// to [-87, 88], where 2^n stays a normal float; NaN stays NaN (r carries it; n is read as 0).
static inline float exp_f32(float x) {
  x = x < -87.0f ? -87.0f : (x > 88.0f ? 88.0f : x);
  const float t = x * 1.44269504088896341f;
  float n = (t + 12582912.0f) - 12582912.0f;  // round to nearest: 1.5 * 2^23 pushes the fraction out
  const float r = (x - n * 0.693145751953125f) - n * 1.428606765330187e-06f;
  float p = 1.0f / 720;
  p = p * r + 1.0f / 120;
  p = p * r + 1.0f / 24;
  p = p * r + 1.0f / 6;
  p = p * r + 0.5f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  n = n == n ? n : 0.0f;  // NaN: converting it to an integer is undefined
  const int32_t bits = (int32_t(n) + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof(scale));
  return p * scale;
}

// Double: libm. Float: branch-free on exp_f32 (1 / (1 + e^-v) is exact to rounding on both sides:
// e^-v is clamped, never inf).
template <class T>
static T sigmoid_of(T v) {
  if constexpr (std::is_same_v<T, double>) {
    return v >= T(0) ? T(1) / (T(1) + std::exp(-v)) : std::exp(v) / (T(1) + std::exp(v));
  } else {
    return 1.0f / (1.0f + exp_f32(-v));
  }
}

// tanh through one exp (libm's tanhf is several times slower): tanh v = sign(v) (1 - e) / (1 + e)
// with e = exp(-2 |v|), which cannot overflow; below |v| = 1/16, where 1 - e cancels, the series
// v - v^3/3 + 2 v^5/15 - 17 v^7/315 (relative error < 1e-9 there), both computed and one
// selected (no branch). Double uses std::tanh.
template <class T>
static T tanh_of(T v) {
  if constexpr (std::is_same_v<T, double>) {
    return std::tanh(v);
  } else {
    const float a = v < 0.0f ? -v : v, v2 = v * v;
    const float series = v * (1.0f + v2 * (-1.0f / 3 + v2 * (2.0f / 15 + v2 * (-17.0f / 315))));
    const float e = exp_f32(-2.0f * a);
    const float t = (1.0f - e) / (1.0f + e);
    return a < 0.0625f ? series : (v < 0.0f ? -t : t);
  }
}

template <class T>
std::vector<Var<T>> lstm_cell(const Var<T>& gates, const Var<T>& h_prev, const Var<T>& c_prev, const MaskTensor& valid) {
  PNP_PROFILE_OP("lstm_cell");
  PNP_CHECK(gates.dim() == 2 && gates.size(1) % 4 == 0, "lstm_cell: gates must be [B, 4H], got ", shape_str(gates.shape()));
  const int64_t b = gates.size(0), hd = gates.size(1) / 4;
  check_same_shape(h_prev.shape(), Shape{b, hd}, "lstm_cell", "h_prev and [B, H]");
  check_same_shape(c_prev.shape(), Shape{b, hd}, "lstm_cell", "c_prev and [B, H]");
  if (valid.defined()) check_same_shape(valid.shape(), Shape{b}, "lstm_cell", "valid mask and [B]");
  Tensor<T> act = Tensor<T>::empty({b, 4 * hd});  // activated gates i, f, g, o
  Tensor<T> h = Tensor<T>::empty({b, hd}), c = Tensor<T>::empty({b, hd});
  const T* pg = gates.value().data();
  const T* ph = h_prev.value().data();
  const T* pc = c_prev.value().data();
#pragma omp parallel for if (b * hd >= 4096)
  for (int64_t r = 0; r < b; ++r) {
    const T* gr = pg + r * 4 * hd;
    T* ar = act.data() + r * 4 * hd;
    const bool keep = !valid.defined() || valid[r];
    for (int64_t j = 0; j < hd; ++j) {
      const T i = sigmoid_of(gr[j]), f = sigmoid_of(gr[hd + j]), gg = tanh_of(gr[2 * hd + j]), o = sigmoid_of(gr[3 * hd + j]);
      ar[j] = i, ar[hd + j] = f, ar[2 * hd + j] = gg, ar[3 * hd + j] = o;
      const T cn = f * pc[r * hd + j] + i * gg;
      c[r * hd + j] = keep ? cn : pc[r * hd + j];
      h[r * hd + j] = keep ? o * tanh_of(cn) : ph[r * hd + j];
    }
  }
  Tensor<T> cv = c_prev.value(), cn = c;
  return record_multi_op<T>("lstm_cell", {h, c}, {gates, h_prev, c_prev},
                            [act, cv, cn, valid, b, hd](const std::vector<Tensor<T>>& g, GradSink<T>& sink) {
                              const Tensor<T>& dh = g[0];
                              const Tensor<T>& dc = g[1];
                              Tensor<T> dgates = Tensor<T>::empty({b, 4 * hd});
                              Tensor<T> dh_prev = Tensor<T>::empty({b, hd}), dc_prev = Tensor<T>::empty({b, hd});
#pragma omp parallel for if (b * hd >= 4096)
                              for (int64_t r = 0; r < b; ++r) {
                                const T* ar = act.data() + r * 4 * hd;
                                T* dr = dgates.data() + r * 4 * hd;
                                const bool keep = !valid.defined() || valid[r];
                                for (int64_t j = 0; j < hd; ++j) {
                                  const int64_t k = r * hd + j;
                                  const T gh = dh.defined() ? dh[k] : T(0), gc = dc.defined() ? dc[k] : T(0);
                                  if (!keep) {
                                    dr[j] = dr[hd + j] = dr[2 * hd + j] = dr[3 * hd + j] = T(0);
                                    dh_prev[k] = gh;
                                    dc_prev[k] = gc;
                                    continue;
                                  }
                                  const T i = ar[j], f = ar[hd + j], gg = ar[2 * hd + j], o = ar[3 * hd + j];
                                  const T tc = tanh_of(cn[k]);
                                  const T dct = gc + gh * o * (T(1) - tc * tc);
                                  dr[j] = dct * gg * i * (T(1) - i);
                                  dr[hd + j] = dct * cv[k] * f * (T(1) - f);
                                  dr[2 * hd + j] = dct * i * (T(1) - gg * gg);
                                  dr[3 * hd + j] = gh * tc * o * (T(1) - o);
                                  dh_prev[k] = T(0);
                                  dc_prev[k] = dct * f;
                                }
                              }
                              sink.add(0, std::move(dgates));
                              if (valid.defined()) sink.add(1, std::move(dh_prev));  // all valid: h_prev reaches h only through the gates
                              sink.add(2, std::move(dc_prev));
                            });
}

template <class T>
std::vector<Var<T>> lstm_sequence(const Var<T>& xw, const Var<T>& w_hh, const Var<T>& b_hh, const IndexTensor& lengths) {
  PNP_PROFILE_OP("lstm_sequence");
  PNP_CHECK(xw.dim() == 3 && xw.size(2) % 4 == 0, "lstm_sequence: input projections must be [B, T, 4H], got ", shape_str(xw.shape()));
  const int64_t b = xw.size(0), steps = xw.size(1), h4 = xw.size(2), hd = h4 / 4;
  check_same_shape(w_hh.shape(), Shape{h4, hd}, "lstm_sequence", "W_hh and [4H, H]");
  check_same_shape(b_hh.shape(), Shape{h4}, "lstm_sequence", "b_hh and [4H]");
  if (lengths.defined()) check_same_shape(lengths.shape(), Shape{b}, "lstm_sequence", "lengths and [B]");
  auto valid = [&lengths](int64_t row, int64_t t) { return !lengths.defined() || t < lengths[row]; };
  // Saved per step, laid out [T, B, ...] so each step is one contiguous block.
  Tensor<T> act = Tensor<T>::empty({steps, b, h4});     // activated gates i, f, g, o
  Tensor<T> c_prev = Tensor<T>::empty({steps, b, hd});  // c before the step
  Tensor<T> h_prev = Tensor<T>::empty({steps, b, hd});  // h before the step (for dW_hh)
  Tensor<T> out = Tensor<T>::empty({b, steps, hd});
  Tensor<T> h = Tensor<T>::zeros({b, hd}), c = Tensor<T>::zeros({b, hd});
  Tensor<T> gates = Tensor<T>::empty({b, h4});
  const T* pxw = xw.value().data();
  const T* pw = w_hh.value().data();
  const T* pb = b_hh.value().data();
  for (int64_t t = 0; t < steps; ++t) {
    std::memcpy(h_prev.data() + t * b * hd, h.data(), size_t(b * hd) * sizeof(T));
    std::memcpy(c_prev.data() + t * b * hd, c.data(), size_t(b * hd) * sizeof(T));
    for (int64_t r = 0; r < b; ++r)
      for (int64_t j = 0; j < h4; ++j) gates[r * h4 + j] = pxw[(r * steps + t) * h4 + j] + pb[j];
    gemm<T>(false, true, b, h4, hd, T(1), h.data(), hd, pw, hd, T(1), gates.data(), h4);  // += h W_hh^T
    T* at = act.data() + t * b * h4;
#pragma omp parallel for if (b * hd >= 4096)
    for (int64_t r = 0; r < b; ++r) {
      const bool keep = valid(r, t);
      for (int64_t j = 0; j < hd; ++j) {
        const T* gr = gates.data() + r * h4;
        T* ar = at + r * h4;
        const T i = sigmoid_of(gr[j]), f = sigmoid_of(gr[hd + j]), gg = tanh_of(gr[2 * hd + j]), o = sigmoid_of(gr[3 * hd + j]);
        ar[j] = i, ar[hd + j] = f, ar[2 * hd + j] = gg, ar[3 * hd + j] = o;
        const int64_t k = r * hd + j;
        if (keep) {
          c[k] = f * c[k] + i * gg;
          h[k] = o * tanh_of(c[k]);
        }
        out[(r * steps + t) * hd + j] = keep ? h[k] : T(0);
      }
    }
  }
  Tensor<T> wv = w_hh.value();
  return record_multi_op<T>("lstm_sequence", {out, h, c}, {xw, w_hh, b_hh},
                            [act, c_prev, h_prev, wv, lengths, b, steps, hd, h4](const std::vector<Tensor<T>>& g, GradSink<T>& sink) {
                              auto valid_row = [&lengths](int64_t row, int64_t t) { return !lengths.defined() || t < lengths[row]; };
                              const Tensor<T>& d_out = g[0];
                              Tensor<T> dh = g[1].defined() ? g[1].clone() : Tensor<T>::zeros({b, hd});
                              Tensor<T> dc = g[2].defined() ? g[2].clone() : Tensor<T>::zeros({b, hd});
                              Tensor<T> dgates = Tensor<T>::empty({steps, b, h4});  // [T, B, 4H]
                              Tensor<T> dh_gates = Tensor<T>::empty({b, hd});
                              for (int64_t t = steps - 1; t >= 0; --t) {
                                const T* at = act.data() + t * b * h4;
                                const T* cp = c_prev.data() + t * b * hd;
                                T* dg = dgates.data() + t * b * h4;
#pragma omp parallel for if (b * hd >= 4096)
                                for (int64_t r = 0; r < b; ++r) {
                                  const bool keep = valid_row(r, t);
                                  for (int64_t j = 0; j < hd; ++j) {
                                    const int64_t k = r * hd + j;
                                    T* dr = dg + r * h4;
                                    if (!keep) {  // the state passed through unchanged; its output was a constant 0
                                      dr[j] = dr[hd + j] = dr[2 * hd + j] = dr[3 * hd + j] = T(0);
                                      continue;
                                    }
                                    const T gh = dh[k] + (d_out.defined() ? d_out[(r * steps + t) * hd + j] : T(0));
                                    const T* ar = at + r * h4;
                                    const T i = ar[j], f = ar[hd + j], gg = ar[2 * hd + j], o = ar[3 * hd + j];
                                    const T cn = f * cp[k] + i * gg, tc = tanh_of(cn);
                                    const T dct = dc[k] + gh * o * (T(1) - tc * tc);
                                    dr[j] = dct * gg * i * (T(1) - i);
                                    dr[hd + j] = dct * cp[k] * f * (T(1) - f);
                                    dr[2 * hd + j] = dct * i * (T(1) - gg * gg);
                                    dr[3 * hd + j] = gh * tc * o * (T(1) - o);
                                    dc[k] = dct * f;
                                  }
                                }
                                // dh_prev = dgates W_hh for the rows that stepped; the others keep their dh.
                                gemm<T>(false, false, b, hd, h4, T(1), dg, h4, wv.data(), hd, T(0), dh_gates.data(), hd);
                                for (int64_t r = 0; r < b; ++r)
                                  if (valid_row(r, t)) std::memcpy(dh.data() + r * hd, dh_gates.data() + r * hd, size_t(hd) * sizeof(T));
                              }
                              if (sink.needs(0)) {  // d xw [B, T, 4H] = dgates re-laid from [T, B, 4H]
                                Tensor<T> dxw = Tensor<T>::empty({b, steps, h4});
                                for (int64_t t = 0; t < steps; ++t)
                                  for (int64_t r = 0; r < b; ++r)
                                    std::memcpy(dxw.data() + (r * steps + t) * h4, dgates.data() + (t * b + r) * h4,
                                                size_t(h4) * sizeof(T));
                                sink.add(0, std::move(dxw));
                              }
                              if (sink.needs(1)) {  // dW_hh = sum_t dgates_t^T h_prev_t: one GEMM over all T x B rows
                                Tensor<T> dw = Tensor<T>::empty({h4, hd});
                                gemm<T>(true, false, h4, hd, steps * b, T(1), dgates.data(), h4, h_prev.data(), hd, T(0), dw.data(), hd);
                                sink.add(1, std::move(dw));
                              }
                              if (sink.needs(2)) {
                                Tensor<T> db = Tensor<T>::zeros({h4});
                                for (int64_t q = 0; q < steps * b; ++q)
                                  for (int64_t j = 0; j < h4; ++j) db[j] += dgates[q * h4 + j];
                                sink.add(2, std::move(db));
                              }
                            });
}

template <class T>
Var<T> batch_norm2d(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, Tensor<T>& running_mean, Tensor<T>& running_var,
                    bool training, double momentum, double eps) {
  PNP_PROFILE_OP("batch_norm2d");
  PNP_CHECK(x.dim() == 4, "batch_norm2d: input must be [N, C, H, W], got ", shape_str(x.shape()));
  const int64_t n = x.size(0), c = x.size(1), hw = x.size(2) * x.size(3), count = n * hw;
  PNP_CHECK(running_mean.shape() == Shape{c} && running_var.shape() == Shape{c}, "batch_norm2d: running statistics must be [", c, "]");
  if (weight.defined()) check_same_shape(weight.shape(), Shape{c}, "batch_norm2d", "weight and [C]");
  if (bias.defined()) check_same_shape(bias.shape(), Shape{c}, "batch_norm2d", "bias and [C]");
  PNP_CHECK(!training || count > 1, "batch_norm2d: training needs more than one value per channel, got ", shape_str(x.shape()));
  const T* px = x.value().data();
  Tensor<T> mean = Tensor<T>::empty({c}), invstd = Tensor<T>::empty({c});
#pragma omp parallel for if (n * c * hw > (1 << 15))
  for (int64_t ch = 0; ch < c; ++ch) {
    if (!training) {
      mean[ch] = running_mean[ch];
      invstd[ch] = T(1) / std::sqrt(running_var[ch] + T(eps));
      continue;
    }
    double s = 0, sq = 0;
    for (int64_t i = 0; i < n; ++i) s += block_sum(px + (i * c + ch) * hw, hw);
    const double mu = s / double(count);
    for (int64_t i = 0; i < n; ++i) sq += block_sq_dev(px + (i * c + ch) * hw, hw, T(mu));
    const double var = sq / double(count);
    mean[ch] = T(mu);
    invstd[ch] = T(1.0 / std::sqrt(var + eps));
    running_mean[ch] = T((1 - momentum) * double(running_mean[ch]) + momentum * mu);
    running_var[ch] = T((1 - momentum) * double(running_var[ch]) + momentum * var * double(count) / double(count - 1));
  }
  Tensor<T> xhat = Tensor<T>::empty(x.shape()), y = Tensor<T>::empty(x.shape());
  const T* w = weight.defined() ? weight.value().data() : nullptr;
  const T* bb = bias.defined() ? bias.value().data() : nullptr;
#pragma omp parallel for collapse(2) if (n * c * hw > (1 << 15))
  for (int64_t i = 0; i < n; ++i)
    for (int64_t ch = 0; ch < c; ++ch) {
      const int64_t base = (i * c + ch) * hw;
      const T mu = mean[ch], is = invstd[ch], scale = w ? w[ch] : T(1), shift = bb ? bb[ch] : T(0);
      for (int64_t q = 0; q < hw; ++q) {
        const T xh = (px[base + q] - mu) * is;
        xhat[base + q] = xh;
        y[base + q] = xh * scale + shift;
      }
    }
  Tensor<T> wv = weight.defined() ? weight.value() : Tensor<T>();
  return record_op<T>("batch_norm2d", std::move(y), {&x, weight.defined() ? &weight : nullptr, bias.defined() ? &bias : nullptr},
                      [xhat, invstd, wv, training, n, c, hw, count](const Tensor<T>& g, GradSink<T>& sink) {
                        Tensor<T> dw = Tensor<T>::empty({c}), db = Tensor<T>::empty({c});
                        Tensor<T> dx = sink.needs(0) ? Tensor<T>::empty(xhat.shape()) : Tensor<T>();
#pragma omp parallel for if (n * c * hw > (1 << 15))
                        for (int64_t ch = 0; ch < c; ++ch) {
                          double sg = 0, sgx = 0;
                          for (int64_t i = 0; i < n; ++i) {
                            const int64_t base = (i * c + ch) * hw;
                            sg += block_sum(g.data() + base, hw);
                            sgx += block_dot(g.data() + base, xhat.data() + base, hw);
                          }
                          dw[ch] = T(sgx), db[ch] = T(sg);
                          if (!dx.defined()) continue;
                          const T scale = wv.defined() ? wv[ch] : T(1);
                          const T k = scale * invstd[ch];
                          // training: dx = k (g - mean(g) - xhat mean(g xhat)); eval: dx = k g
                          const T mg = training ? T(sg / double(count)) : T(0), mgx = training ? T(sgx / double(count)) : T(0);
                          for (int64_t i = 0; i < n; ++i) {
                            const int64_t base = (i * c + ch) * hw;
                            for (int64_t q = 0; q < hw; ++q) dx[base + q] = k * (g[base + q] - mg - xhat[base + q] * mgx);
                          }
                        }
                        if (dx.defined()) sink.add(0, std::move(dx));
                        sink.add(1, std::move(dw));
                        sink.add(2, std::move(db));
                      });
}

template <class T>
Var<T> group_norm(const Var<T>& x, int64_t groups, const Var<T>& weight, const Var<T>& bias, double eps) {
  PNP_PROFILE_OP("group_norm");
  PNP_CHECK(x.dim() >= 2, "group_norm: input must be [N, C, ...], got ", shape_str(x.shape()));
  const int64_t n = x.size(0), c = x.size(1), spatial = x.numel() / std::max<int64_t>(n * c, 1);
  PNP_CHECK(groups > 0 && c % groups == 0, "group_norm: ", c, " channels do not divide into ", groups, " groups");
  if (weight.defined()) check_same_shape(weight.shape(), Shape{c}, "group_norm", "weight and [C]");
  if (bias.defined()) check_same_shape(bias.shape(), Shape{c}, "group_norm", "bias and [C]");
  const int64_t cpg = c / groups, count = cpg * spatial;
  const T* px = x.value().data();
  // Saved for backward: x itself (alive anyway as the input) and each group's mean and
  // 1 / std; xhat is recomputed there, which spares writing a second full-size tensor here.
  Tensor<T> y = Tensor<T>::empty(x.shape()), mean = Tensor<T>::empty({n * groups}), invstd = Tensor<T>::empty({n * groups});
  const T* w = weight.defined() ? weight.value().data() : nullptr;
  const T* bb = bias.defined() ? bias.value().data() : nullptr;
#pragma omp parallel for if (x.numel() > (1 << 15))
  for (int64_t ng = 0; ng < n * groups; ++ng) {
    const int64_t base = ng * count;  // a group's channels are contiguous
    // One pass: sums of (x - K) and (x - K)^2 shifted by the group's first value K, which keeps
    // the variance exact to float rounding even when |mean| >> std.
    const T shift0 = px[base];
    double s1 = 0, s2 = 0;
    for (int64_t i0 = 0; i0 < count; i0 += 4096) {
      const int64_t m = std::min<int64_t>(4096, count - i0);
      T a1 = 0, a2 = 0;
#pragma omp simd reduction(+ : a1, a2)
      for (int64_t i = 0; i < m; ++i) {
        const T d = px[base + i0 + i] - shift0;
        a1 += d;
        a2 += d * d;
      }
      s1 += double(a1), s2 += double(a2);
    }
    const double m1 = s1 / double(count);
    const double var = std::max(0.0, s2 / double(count) - m1 * m1);
    const T mu = T(double(shift0) + m1), is = T(1.0 / std::sqrt(var + eps));
    mean[ng] = mu, invstd[ng] = is;
    const int64_t g0 = (ng % groups) * cpg;
    for (int64_t k = 0; k < cpg; ++k) {
      const T scale = (w ? w[g0 + k] : T(1)) * is;
      const T offset = (bb ? bb[g0 + k] : T(0)) - mu * scale;
      const T* src = px + base + k * spatial;
      T* dst = y.data() + base + k * spatial;
      for (int64_t q = 0; q < spatial; ++q) dst[q] = src[q] * scale + offset;
    }
  }
  Tensor<T> wv = weight.defined() ? weight.value() : Tensor<T>();
  Tensor<T> xv = x.value();
  return record_op<T>("group_norm", std::move(y), {&x, weight.defined() ? &weight : nullptr, bias.defined() ? &bias : nullptr},
                      [xv, mean, invstd, wv, n, c, groups, cpg, spatial, count](const Tensor<T>& g, GradSink<T>& sink) {
                        // One pass for the per-(n, c) sums of g and g x; every other sum derives from them:
                        // sum g xhat = is (sum g x - mu sum g); sum dxhat = sum_c w_c sg_c and
                        // sum dxhat xhat = sum_c w_c sgx_c over a group.
                        std::vector<double> sg(size_t(n * c)), sgx(size_t(n * c));
#pragma omp parallel for if (xv.numel() > (1 << 15))
                        for (int64_t nc = 0; nc < n * c; ++nc) {
                          const int64_t ng = (nc / c) * groups + (nc % c) / cpg;
                          const double sum_g = block_sum(g.data() + nc * spatial, spatial);
                          sg[size_t(nc)] = sum_g;
                          sgx[size_t(nc)] = double(invstd[ng]) * (block_dot(g.data() + nc * spatial, xv.data() + nc * spatial, spatial) -
                                                                  double(mean[ng]) * sum_g);
                        }
                        Tensor<T> dw = Tensor<T>::empty({c}), db = Tensor<T>::empty({c});
                        for (int64_t ch = 0; ch < c; ++ch) {
                          double a = 0, b2 = 0;
                          for (int64_t i = 0; i < n; ++i) a += sgx[size_t(i * c + ch)], b2 += sg[size_t(i * c + ch)];
                          dw[ch] = T(a), db[ch] = T(b2);
                        }
                        if (sink.needs(0)) {
                          Tensor<T> dx = Tensor<T>::empty(xv.shape());
#pragma omp parallel for if (xv.numel() > (1 << 15))
                          for (int64_t ng = 0; ng < n * groups; ++ng) {
                            const int64_t base = ng * count, g0 = (ng % groups) * cpg, i = ng / groups;
                            // dxhat = g w; dx = invstd (dxhat - mean(dxhat) - xhat mean(dxhat xhat))
                            double s1 = 0, s2 = 0;
                            for (int64_t k = 0; k < cpg; ++k) {
                              const double scale = wv.defined() ? double(wv[g0 + k]) : 1.0;
                              s1 += scale * sg[size_t(i * c + g0 + k)];
                              s2 += scale * sgx[size_t(i * c + g0 + k)];
                            }
                            const T m1 = T(s1 / double(count)), m2 = T(s2 / double(count)), is = invstd[ng], mu = mean[ng];
                            for (int64_t k = 0; k < cpg; ++k) {
                              const T scale = wv.defined() ? wv[g0 + k] : T(1);
                              const T* gk = g.data() + base + k * spatial;
                              const T* xk = xv.data() + base + k * spatial;
                              T* dk = dx.data() + base + k * spatial;
                              for (int64_t q = 0; q < spatial; ++q) dk[q] = is * (gk[q] * scale - m1 - (xk[q] - mu) * is * m2);
                            }
                          }
                          sink.add(0, std::move(dx));
                        }
                        sink.add(1, std::move(dw));
                        sink.add(2, std::move(db));
                      });
}

#define PNP_INSTANTIATE_NN_OPS(T)                                                                                          \
  template Var<T> linear(const Var<T>&, const Var<T>&, const Var<T>&);                                                     \
  template std::vector<Var<T>> lstm_cell(const Var<T>&, const Var<T>&, const Var<T>&, const MaskTensor&);                  \
  template std::vector<Var<T>> lstm_sequence(const Var<T>&, const Var<T>&, const Var<T>&, const IndexTensor&);             \
  template Var<T> batch_norm2d(const Var<T>&, const Var<T>&, const Var<T>&, Tensor<T>&, Tensor<T>&, bool, double, double); \
  template Var<T> group_norm(const Var<T>&, int64_t, const Var<T>&, const Var<T>&, double);
PNP_INSTANTIATE_NN_OPS(float)
PNP_INSTANTIATE_NN_OPS(double)

}  // namespace pnp
