// Bilinear sampling; see sample.h.
#include "autograd/ops/sample.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

// Beyond one cell outside the map every corner is outside (and floor() could overflow int64).
template <class T>
static bool far_outside(T coordinate, int64_t extent) {
  return !(coordinate >= T(-1) && coordinate < T(extent));
}

// Both layouts: the value of channel ch at cell (y, x) lies at (y w + x) pixel_stride + ch
// channel_stride (NCHW: 1 and h w; NHWC: c and 1), so the two give the same sums in the same order.
template <class T>
static Var<T> bilinear_sample_any(const char* op, const Var<T>& map, const Var<T>& points, bool nhwc) {
  PNP_CHECK(map.dim() == 3, op, ": map must be ", nhwc ? "[H, W, C]" : "[C, H, W]", ", got ", shape_str(map.shape()));
  PNP_CHECK(points.dim() == 2 && points.size(1) == 2, op, ": points must be [K, 2] (u, v), got ", shape_str(points.shape()));
  const int64_t c = map.size(nhwc ? 2 : 0), h = map.size(nhwc ? 0 : 1), w = map.size(nhwc ? 1 : 2), k = points.size(0);
  const int64_t pixel_stride = nhwc ? c : 1, channel_stride = nhwc ? 1 : h * w;
  Tensor<T> out = Tensor<T>::zeros({k, c});
  const T* m = map.value().data();
  const T* pts = points.value().data();
  auto inside = [h, w](int64_t y, int64_t x) { return y >= 0 && y < h && x >= 0 && x < w; };
  for (int64_t i = 0; i < k; ++i) {
    const T u = pts[2 * i], v = pts[2 * i + 1];
    if (!std::isfinite(u) || !std::isfinite(v)) throw Error(detail::concat(op, ": point ", i, " is not finite"));
    if (far_outside(u, w) || far_outside(v, h)) continue;  // every corner is outside: 0
    const int64_t x0 = int64_t(std::floor(u)), y0 = int64_t(std::floor(v));
    const T tx = u - T(x0), ty = v - T(y0);
    const T wts[4] = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
    const int64_t ys[4] = {y0, y0, y0 + 1, y0 + 1}, xs[4] = {x0, x0 + 1, x0, x0 + 1};
    T* row = out.data() + i * c;
    for (int corner = 0; corner < 4; ++corner) {
      if (!inside(ys[corner], xs[corner])) continue;
      const T* src = m + (ys[corner] * w + xs[corner]) * pixel_stride;
      for (int64_t ch = 0; ch < c; ++ch) row[ch] += wts[corner] * src[ch * channel_stride];
    }
  }
  Tensor<T> mv = points.requires_grad() ? map.value() : Tensor<T>();
  Tensor<T> pv = points.value();
  Shape map_shape = map.shape();
  return record_op<T>(op, std::move(out), {&map, &points},
                      [mv, pv, map_shape, inside, c, h, w, pixel_stride, channel_stride](const Tensor<T>& g, GradSink<T>& sink) {
                        const int64_t k_ = pv.size(0);
                        Tensor<T> dmap = sink.needs(0) ? Tensor<T>::zeros(map_shape) : Tensor<T>();
                        Tensor<T> dpts = sink.needs(1) ? Tensor<T>::zeros(pv.shape()) : Tensor<T>();
                        for (int64_t i = 0; i < k_; ++i) {
                          const T u = pv[2 * i], v = pv[2 * i + 1];
                          if (far_outside(u, w) || far_outside(v, h)) continue;
                          const int64_t x0 = int64_t(std::floor(u)), y0 = int64_t(std::floor(v));
                          const T tx = u - T(x0), ty = v - T(y0);
                          const T wts[4] = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
                          // d weight / du and d weight / dv for the four corners.
                          const T du[4] = {-(1 - ty), (1 - ty), -ty, ty};
                          const T dv[4] = {-(1 - tx), -tx, (1 - tx), tx};
                          const int64_t ys[4] = {y0, y0, y0 + 1, y0 + 1}, xs[4] = {x0, x0 + 1, x0, x0 + 1};
                          const T* grow = g.data() + i * c;
                          T gu = 0, gv = 0;
                          for (int corner = 0; corner < 4; ++corner) {
                            if (!inside(ys[corner], xs[corner])) continue;
                            const int64_t offset = (ys[corner] * w + xs[corner]) * pixel_stride;
                            if (dmap.defined())
                              for (int64_t ch = 0; ch < c; ++ch) dmap[offset + ch * channel_stride] += wts[corner] * grow[ch];
                            if (dpts.defined()) {
                              T dot = 0;
                              for (int64_t ch = 0; ch < c; ++ch) dot += grow[ch] * mv[offset + ch * channel_stride];
                              gu += du[corner] * dot;
                              gv += dv[corner] * dot;
                            }
                          }
                          if (dpts.defined()) dpts[2 * i] = gu, dpts[2 * i + 1] = gv;
                        }
                        if (dmap.defined()) sink.add(0, std::move(dmap));
                        if (dpts.defined()) sink.add(1, std::move(dpts));
                      });
}

template <class T>
Var<T> bilinear_sample(const Var<T>& map, const Var<T>& points) {
  PNP_PROFILE_OP("bilinear_sample");
  return bilinear_sample_any("bilinear_sample", map, points, false);
}

template <class T>
Var<T> bilinear_sample_nhwc(const Var<T>& map, const Var<T>& points) {
  PNP_PROFILE_OP("bilinear_sample");
  return bilinear_sample_any("bilinear_sample_nhwc", map, points, true);
}

template Var<float> bilinear_sample(const Var<float>&, const Var<float>&);
template Var<double> bilinear_sample(const Var<double>&, const Var<double>&);
template Var<float> bilinear_sample_nhwc(const Var<float>&, const Var<float>&);
template Var<double> bilinear_sample_nhwc(const Var<double>&, const Var<double>&);

}  // namespace pnp
