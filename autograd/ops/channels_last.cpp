// Channels-last layout changes, GroupNorm and nearest upsampling; see channels_last.h.
#include "autograd/ops/channels_last.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>
#include <vector>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

template <class T>
void transpose_images(const T* src, int64_t images, int64_t rows, int64_t cols, T* dst) {
  constexpr int64_t B = 16;
  const int64_t row_tiles = (rows + B - 1) / B, col_tiles = (cols + B - 1) / B;
#pragma omp parallel for if (images * rows * cols > (1 << 15))
  for (int64_t job = 0; job < images * row_tiles * col_tiles; ++job) {
    const int64_t n = job / (row_tiles * col_tiles), i0 = (job / col_tiles) % row_tiles * B, j0 = job % col_tiles * B;
    const T* s = src + n * rows * cols;
    T* d = dst + n * rows * cols;
    for (int64_t j = j0; j < std::min(cols, j0 + B); ++j)
      for (int64_t i = i0; i < std::min(rows, i0 + B); ++i) d[j * rows + i] = s[i * cols + j];
  }
}

template void transpose_images(const float*, int64_t, int64_t, int64_t, float*);
template void transpose_images(const double*, int64_t, int64_t, int64_t, double*);

namespace {

// [N, A, B] -> [N, B, A] of a 4-d tensor viewed as images of A x B: nchw_to_nhwc has A = C,
// B = H W; nhwc_to_nchw has A = H W, B = C.
template <class T>
Tensor<T> swap_inner(const Tensor<T>& x, int64_t a, int64_t b, const Shape& out_shape) {
  Tensor<T> y = Tensor<T>::empty(out_shape);
  transpose_images(x.data(), x.numel() / std::max<int64_t>(a * b, 1), a, b, y.data());
  return y;
}

// GroupNorm's sums over a [n, pixels, c] tensor run in fixed chunks of pixels: float per channel
// within a chunk, the chunks added in double in order, so a sum does not depend on the thread
// count.
constexpr int64_t kPixelChunk = 256;

struct GnShape {
  int64_t n, c, pixels, groups;
  int64_t cpg() const { return c / groups; }
  int64_t count() const { return cpg() * pixels; }  // values per (image, group)
  int64_t chunks() const { return (pixels + kPixelChunk - 1) / kPixelChunk; }
};

// As group_norm: one pass of sums of (x - K) and (x - K)^2 shifted by the group's first value K
// (its channel g0 at pixel 0, the same element), per chunk of pixels in float; then each
// (image, group)'s mean and 1 / std, [n groups] each.
template <class T>
void gn_statistics(const T* px, const GnShape& s, double eps, Tensor<T>& mean, Tensor<T>& invstd) {
  const int64_t c = s.c, cpg = s.cpg(), chunks = s.chunks(), groups = s.groups;
  std::vector<double> part1(size_t(s.n * chunks * groups)), part2(size_t(s.n * chunks * groups));  // [n, chunks, groups]
#pragma omp parallel if (s.n * s.pixels * c > (1 << 15))
  {
    std::vector<T> shift(static_cast<size_t>(c)), a1(static_cast<size_t>(c)), a2(static_cast<size_t>(c));  // [c], one set a thread
#pragma omp for
    for (int64_t job = 0; job < s.n * chunks; ++job) {
      const int64_t i = job / chunks, p0 = job % chunks * kPixelChunk, p1 = std::min(s.pixels, p0 + kPixelChunk);
      const T* image = px + i * s.pixels * c;  // [pixels, c]
      std::fill(a1.begin(), a1.end(), T(0)), std::fill(a2.begin(), a2.end(), T(0));
      for (int64_t ch = 0; ch < c; ++ch) shift[size_t(ch)] = image[ch / cpg * cpg];
      for (int64_t p = p0; p < p1; ++p) {
        const T* row = image + p * c;
#pragma omp simd
        for (int64_t ch = 0; ch < c; ++ch) {
          const T d = row[ch] - shift[size_t(ch)];
          a1[size_t(ch)] += d;
          a2[size_t(ch)] += d * d;
        }
      }
      for (int64_t gr = 0; gr < groups; ++gr) {
        double s1 = 0, s2 = 0;
        for (int64_t k = gr * cpg; k < (gr + 1) * cpg; ++k) s1 += double(a1[size_t(k)]), s2 += double(a2[size_t(k)]);
        part1[size_t(job * groups + gr)] = s1, part2[size_t(job * groups + gr)] = s2;
      }
    }
  }
  for (int64_t ng = 0; ng < s.n * groups; ++ng) {
    const int64_t i = ng / groups, gr = ng % groups;
    double s1 = 0, s2 = 0;
    for (int64_t ch = 0; ch < chunks; ++ch)
      s1 += part1[size_t((i * chunks + ch) * groups + gr)], s2 += part2[size_t((i * chunks + ch) * groups + gr)];
    const double m1 = s1 / double(s.count());
    const double var = std::max(0.0, s2 / double(s.count()) - m1 * m1);
    const T shift0 = px[i * s.pixels * c + gr * cpg];
    mean[ng] = T(double(shift0) + m1), invstd[ng] = T(1.0 / std::sqrt(var + eps));
  }
}

// y = x scale + offset per (image, channel), scale = w is, offset = b - mu scale (as group_norm),
// then relu when asked.
template <class T>
void gn_apply(const T* px, const GnShape& s, const T* w, const T* b, const Tensor<T>& mean, const Tensor<T>& invstd, bool relu, T* y) {
  const int64_t c = s.c, cpg = s.cpg();
  std::vector<T> scale(size_t(s.n * c)), offset(size_t(s.n * c));  // [n, c]
  for (int64_t i = 0; i < s.n; ++i)
    for (int64_t k = 0; k < c; ++k) {
      const int64_t ng = i * s.groups + k / cpg;
      const T sc = (w ? w[k] : T(1)) * invstd[ng];
      scale[size_t(i * c + k)] = sc, offset[size_t(i * c + k)] = (b ? b[k] : T(0)) - mean[ng] * sc;
    }
#pragma omp parallel for if (s.n * s.pixels * c > (1 << 15))
  for (int64_t row = 0; row < s.n * s.pixels; ++row) {
    const T* src = px + row * c;
    const T* sc = scale.data() + row / s.pixels * c;
    const T* of = offset.data() + row / s.pixels * c;
    T* dst = y + row * c;
    if (relu) {
#pragma omp simd
      for (int64_t ch = 0; ch < c; ++ch) {
        const T v = src[ch] * sc[ch] + of[ch];
        dst[ch] = v > T(0) ? v : T(0);
      }
    } else {
#pragma omp simd
      for (int64_t ch = 0; ch < c; ++ch) dst[ch] = src[ch] * sc[ch] + of[ch];
    }
  }
}

// The gradient at the norm's output: g, or with the fused ReLU relu's backward first, g [y > 0]
// as relu computes it, formed where it is read (no tensor of it).
template <class T, bool kRelu>
inline T gn_out_grad(const T* g, const T* y, int64_t i) {
  return kRelu ? g[i] * T(y[i] > T(0)) : g[i];
}

// Backward's per-(image, channel) sums [n c]: sg = sum g, sgx = sum g xhat = is (sum g x - mu sg),
// in chunks of pixels as the statistics.
template <class T, bool kRelu>
void gn_grad_sums(const T* g, const T* x, const T* y, const GnShape& s, const Tensor<T>& mean, const Tensor<T>& invstd,
                  std::vector<double>& sg, std::vector<double>& sgx) {
  const int64_t c = s.c, chunks = s.chunks();
  std::vector<double> part_g(size_t(s.n * chunks * c)), part_gx(size_t(s.n * chunks * c));  // [n, chunks, c]
#pragma omp parallel if (s.n * s.pixels * c > (1 << 15))
  {
    std::vector<T> ag(static_cast<size_t>(c)), agx(static_cast<size_t>(c));  // [c], one pair a thread
#pragma omp for
    for (int64_t job = 0; job < s.n * chunks; ++job) {
      const int64_t i = job / chunks, p0 = job % chunks * kPixelChunk, p1 = std::min(s.pixels, p0 + kPixelChunk);
      std::fill(ag.begin(), ag.end(), T(0)), std::fill(agx.begin(), agx.end(), T(0));
      for (int64_t p = p0; p < p1; ++p) {
        const int64_t base = (i * s.pixels + p) * c;
#pragma omp simd
        for (int64_t ch = 0; ch < c; ++ch) {
          const T gc = gn_out_grad<T, kRelu>(g, y, base + ch);
          ag[size_t(ch)] += gc;
          agx[size_t(ch)] += gc * x[base + ch];
        }
      }
      for (int64_t ch = 0; ch < c; ++ch)
        part_g[size_t(job * c + ch)] = double(ag[size_t(ch)]), part_gx[size_t(job * c + ch)] = double(agx[size_t(ch)]);
    }
  }
  sg.assign(size_t(s.n * c), 0.0), sgx.assign(size_t(s.n * c), 0.0);
  for (int64_t i = 0; i < s.n; ++i)
    for (int64_t ch = 0; ch < c; ++ch) {
      double a = 0, b = 0;
      for (int64_t k = 0; k < chunks; ++k) a += part_g[size_t((i * chunks + k) * c + ch)], b += part_gx[size_t((i * chunks + k) * c + ch)];
      const int64_t ng = i * s.groups + ch / s.cpg();
      sg[size_t(i * c + ch)] = a;
      sgx[size_t(i * c + ch)] = double(invstd[ng]) * (b - double(mean[ng]) * a);
    }
}

// dx = is (g w - mean(dxhat) - (x - mu) is mean(dxhat xhat)) per group, as group_norm, written as
// k_g g + k_x x + k_0 per (image, channel). dx may be y's own buffer (each element is read first).
template <class T, bool kRelu>
void gn_input_grad(const T* g, const T* x, const T* y, const GnShape& s, const T* w, const std::vector<double>& sg,
                   const std::vector<double>& sgx, const Tensor<T>& mean, const Tensor<T>& invstd, T* dx) {
  const int64_t c = s.c, cpg = s.cpg();
  std::vector<T> k_g(size_t(s.n * c)), k_x(size_t(s.n * c)), k_0(size_t(s.n * c));  // [n, c]
  for (int64_t ng = 0; ng < s.n * s.groups; ++ng) {
    const int64_t i = ng / s.groups, g0 = ng % s.groups * cpg;
    double s1 = 0, s2 = 0;
    for (int64_t k = g0; k < g0 + cpg; ++k) {
      const double sc = w ? double(w[k]) : 1.0;
      s1 += sc * sg[size_t(i * c + k)];
      s2 += sc * sgx[size_t(i * c + k)];
    }
    const T m1 = T(s1 / double(s.count())), m2 = T(s2 / double(s.count())), is = invstd[ng], mu = mean[ng];
    for (int64_t k = g0; k < g0 + cpg; ++k) {
      const T sc = w ? w[k] : T(1);
      k_g[size_t(i * c + k)] = is * sc;
      k_x[size_t(i * c + k)] = -is * is * m2;
      k_0[size_t(i * c + k)] = is * (mu * is * m2 - m1);
    }
  }
#pragma omp parallel for if (s.n * s.pixels * c > (1 << 15))
  for (int64_t row = 0; row < s.n * s.pixels; ++row) {
    const int64_t base = row / s.pixels * c, at = row * c;
#pragma omp simd
    for (int64_t ch = 0; ch < c; ++ch) {
      const T gc = gn_out_grad<T, kRelu>(g, y, at + ch);
      dx[at + ch] = k_g[size_t(base + ch)] * gc + k_x[size_t(base + ch)] * x[at + ch] + k_0[size_t(base + ch)];
    }
  }
}

}  // namespace

template <class T>
Tensor<T> nchw_to_nhwc_tensor(const Tensor<T>& x) {
  PNP_CHECK(x.dim() == 4, "nchw_to_nhwc: input must be [N, C, H, W], got ", shape_str(x.shape()));
  const Shape& s = x.shape();
  return swap_inner(x, s[1], s[2] * s[3], Shape{s[0], s[2], s[3], s[1]});
}

template <class T>
Tensor<T> nhwc_to_nchw_tensor(const Tensor<T>& x) {
  PNP_CHECK(x.dim() == 4, "nhwc_to_nchw: input must be [N, H, W, C], got ", shape_str(x.shape()));
  const Shape& s = x.shape();
  return swap_inner(x, s[1] * s[2], s[3], Shape{s[0], s[3], s[1], s[2]});
}

template <class T>
Var<T> nchw_to_nhwc(const Var<T>& x) {
  PNP_PROFILE_OP("nchw_to_nhwc");
  PNP_CHECK(x.dim() == 4, "nchw_to_nhwc: input must be [N, C, H, W], got ", shape_str(x.shape()));
  return record_op<T>("nchw_to_nhwc", nchw_to_nhwc_tensor(x.value()), {&x},
                      [](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, nhwc_to_nchw_tensor(g)); });
}

template <class T>
Var<T> nhwc_to_nchw(const Var<T>& x) {
  PNP_PROFILE_OP("nhwc_to_nchw");
  PNP_CHECK(x.dim() == 4, "nhwc_to_nchw: input must be [N, H, W, C], got ", shape_str(x.shape()));
  return record_op<T>("nhwc_to_nchw", nhwc_to_nchw_tensor(x.value()), {&x},
                      [](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, nchw_to_nhwc_tensor(g)); });
}

template <class T>
Var<T> group_norm_nhwc(const Var<T>& x, int64_t groups, const Var<T>& weight, const Var<T>& bias, double eps, bool relu_after) {
  PNP_PROFILE_OP("group_norm");
  PNP_CHECK(x.dim() == 4, "group_norm_nhwc: input must be [N, H, W, C], got ", shape_str(x.shape()));
  const GnShape s{x.size(0), x.size(3), x.size(1) * x.size(2), groups};
  PNP_CHECK(s.pixels > 0 && s.n > 0, "group_norm_nhwc: input ", shape_str(x.shape()), " is empty");
  PNP_CHECK(groups > 0 && s.c % groups == 0, "group_norm_nhwc: ", s.c, " channels do not divide into ", groups, " groups");
  if (weight.defined())
    PNP_CHECK(weight.shape() == Shape{s.c}, "group_norm_nhwc: weight must be [", s.c, "], got ", shape_str(weight.shape()));
  if (bias.defined()) PNP_CHECK(bias.shape() == Shape{s.c}, "group_norm_nhwc: bias must be [", s.c, "], got ", shape_str(bias.shape()));
  Tensor<T> mean = Tensor<T>::empty({s.n * groups}), invstd = Tensor<T>::empty({s.n * groups});  // [n groups]
  gn_statistics(x.value().data(), s, eps, mean, invstd);
  Tensor<T> y = Tensor<T>::empty(x.shape());  // [N, H, W, C]
  gn_apply(x.value().data(), s, weight.defined() ? weight.value().data() : nullptr, bias.defined() ? bias.value().data() : nullptr, mean,
           invstd, relu_after, y.data());
  Tensor<T> wv = weight.defined() ? weight.value() : Tensor<T>();
  Tensor<T> xv = x.value(), yv = relu_after ? y : Tensor<T>();  // yv: the fused ReLU's mask
  return record_op<T>("group_norm", std::move(y), {&x, weight.defined() ? &weight : nullptr, bias.defined() ? &bias : nullptr},
                      [xv, yv, mean, invstd, wv, s](const Tensor<T>& g, GradSink<T>& sink) mutable {
                        const T* w = wv.defined() ? wv.data() : nullptr;
                        const T* y_saved = yv.defined() ? yv.data() : nullptr;
                        std::vector<double> sg, sgx;  // [n c]
                        if (y_saved)
                          gn_grad_sums<T, true>(g.data(), xv.data(), y_saved, s, mean, invstd, sg, sgx);
                        else
                          gn_grad_sums<T, false>(g.data(), xv.data(), nullptr, s, mean, invstd, sg, sgx);
                        Tensor<T> dw = Tensor<T>::empty({s.c}), db = Tensor<T>::empty({s.c});
                        for (int64_t ch = 0; ch < s.c; ++ch) {
                          double a = 0, b = 0;
                          for (int64_t i = 0; i < s.n; ++i) a += sgx[size_t(i * s.c + ch)], b += sg[size_t(i * s.c + ch)];
                          dw[ch] = T(a), db[ch] = T(b);
                        }
                        if (sink.needs(0)) {
                          // The saved output, when nothing else holds it, takes dx (Note [Memory reuse]).
                          Tensor<T> dx =
                              y_saved && yv.storage_use_count() == 1 ? std::move(yv) : Tensor<T>::empty(xv.shape());  // [N, H, W, C]
                          if (y_saved)
                            gn_input_grad<T, true>(g.data(), xv.data(), y_saved, s, w, sg, sgx, mean, invstd, dx.data());
                          else
                            gn_input_grad<T, false>(g.data(), xv.data(), nullptr, s, w, sg, sgx, mean, invstd, dx.data());
                          sink.add(0, std::move(dx));
                        }
                        sink.add(1, std::move(dw));
                        sink.add(2, std::move(db));
                      });
}

template <class T>
Var<T> upsample_nearest_nhwc(const Var<T>& x, int64_t factor) {
  PNP_PROFILE_OP("upsample_nearest");
  PNP_CHECK(x.dim() == 4, "upsample_nearest_nhwc: input must be [N, H, W, C], got ", shape_str(x.shape()));
  PNP_CHECK(factor >= 1, "upsample_nearest_nhwc: factor must be >= 1, got ", factor);
  const int64_t n = x.size(0), h = x.size(1), w = x.size(2), c = x.size(3), ho = h * factor, wo = w * factor;
  Tensor<T> y = Tensor<T>::empty({n, ho, wo, c});  // [N, H f, W f, C]
  const T* px = x.value().data();
#pragma omp parallel for if (n * ho * wo * c > (1 << 15))
  for (int64_t row = 0; row < n * h; ++row) {  // a source row, widened once, then copied to the other factor - 1 rows
    const T* src = px + row * w * c;
    T* first = y.data() + row * factor * wo * c;
    for (int64_t k = 0; k < w; ++k)
      for (int64_t t = 0; t < factor; ++t) std::memcpy(first + (k * factor + t) * c, src + k * c, size_t(c) * sizeof(T));
    for (int64_t t = 1; t < factor; ++t) std::memcpy(first + t * wo * c, first, size_t(wo * c) * sizeof(T));
  }
  const Shape in_shape = x.shape();
  return record_op<T>("upsample_nearest", std::move(y), {&x}, [in_shape, factor, n, h, w, c, wo](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::zeros(in_shape);  // [N, H, W, C]
#pragma omp parallel for if (n * h * factor * wo * c > (1 << 15))
    for (int64_t row = 0; row < n * h; ++row) {
      T* dst = dx.data() + row * w * c;
      for (int64_t a = 0; a < factor; ++a) {  // upsample_nearest's order: output rows, then the factor columns
        const T* src = g.data() + (row * factor + a) * wo * c;
        for (int64_t k = 0; k < w; ++k)
          for (int64_t t = 0; t < factor; ++t) {
            const T* s = src + (k * factor + t) * c;
            T* d = dst + k * c;
#pragma omp simd
            for (int64_t ch = 0; ch < c; ++ch) d[ch] += s[ch];
          }
      }
    }
    sink.add(0, std::move(dx));
  });
}

#define PNP_INSTANTIATE_CHANNELS_LAST(T)                                                               \
  template Tensor<T> nchw_to_nhwc_tensor(const Tensor<T>&);                                            \
  template Tensor<T> nhwc_to_nchw_tensor(const Tensor<T>&);                                            \
  template Var<T> nchw_to_nhwc(const Var<T>&);                                                         \
  template Var<T> nhwc_to_nchw(const Var<T>&);                                                         \
  template Var<T> group_norm_nhwc(const Var<T>&, int64_t, const Var<T>&, const Var<T>&, double, bool); \
  template Var<T> upsample_nearest_nhwc(const Var<T>&, int64_t);
PNP_INSTANTIATE_CHANNELS_LAST(float)
PNP_INSTANTIATE_CHANNELS_LAST(double)

}  // namespace pnp
