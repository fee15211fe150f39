// The sparse input convolution; see sparse_input.h.
#include "pnpnet/sparse_input.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "autograd/error.h"
#include "autograd/profiler.h"
#include "layers/init.h"

namespace pnp {

namespace {

struct Geometry {
  int64_t channels, rows, columns, filters, kh, kw, sh, sw, ph, pw, out_rows, out_columns;
};

// Calls visit(channel, output row, output column, ky, kx) for every (cell, kernel tap) that
// lands inside the output, for the cells cells[begin, end) and output rows in [y0, y1).
template <class Visit>
void for_each_tap(const int64_t* cells, const Geometry& g, int64_t begin, int64_t end, int64_t y0, int64_t y1, Visit visit) {
  const int64_t plane = g.rows * g.columns;
  for (int64_t k = begin; k < end; ++k) {
    const int64_t cell = cells[k], c = cell / plane, r = (cell / g.columns) % g.rows, q = cell % g.columns;
    for (int64_t a = 0; a < g.kh; ++a) {
      const int64_t num_y = r + g.ph - a;
      if (num_y < 0 || num_y % g.sh != 0) continue;
      const int64_t y = num_y / g.sh;
      if (y < y0 || y >= y1) continue;
      for (int64_t b = 0; b < g.kw; ++b) {
        const int64_t num_x = q + g.pw - b;
        if (num_x < 0 || num_x % g.sw != 0) continue;
        const int64_t x = num_x / g.sw;
        if (x >= g.out_columns) continue;
        visit(c, y, x, a, b);
      }
    }
  }
}

// The cells bucketed by their input row, in cell order within a row (channel, then column): a
// counting sort, O(cells). A band of output rows then visits the input rows that reach it, in
// order, and each row's cells write to the kh / sh output rows around it, which stay in cache
// (in cell order, channel-major, every channel swept the whole output). Every output pixel adds
// its contributions in the order (input row, channel, column), whatever the bands.
struct CellsByRow {
  std::vector<int64_t> start;  // [rows + 1]: row r's cells are cells[start[r], start[r + 1])
  std::vector<int64_t> cells;
};

CellsByRow cells_by_row(const OccupiedVoxels& in, const Geometry& g) {
  CellsByRow out;
  out.start.assign(size_t(g.rows + 1), 0);
  const int64_t* cells = in.cells.data();
  const int64_t n = in.cells.numel();
  for (int64_t k = 0; k < n; ++k) ++out.start[size_t((cells[k] / g.columns) % g.rows + 1)];
  for (int64_t r = 0; r < g.rows; ++r) out.start[size_t(r + 1)] += out.start[size_t(r)];
  out.cells.resize(size_t(n));
  std::vector<int64_t> next(out.start.begin(), out.start.end() - 1);
  for (int64_t k = 0; k < n; ++k) out.cells[size_t(next[size_t((cells[k] / g.columns) % g.rows)]++)] = cells[k];
  return out;
}

}  // namespace

template <class T>
Var<T> sparse_conv2d(const OccupiedVoxels& input, const Var<T>& weight, const Var<T>& bias, const Conv2dOptions& o, bool channels_last) {
  PNP_PROFILE_OP("sparse_conv2d");
  PNP_CHECK(weight.dim() == 4, "sparse_conv2d: weight must be [F, C, KH, KW], got ", shape_str(weight.shape()));
  PNP_CHECK(o.groups == 1 && o.dilation[0] == 1 && o.dilation[1] == 1, "sparse_conv2d: groups and dilation must be 1");
  PNP_CHECK(weight.size(1) == input.channels, "sparse_conv2d: weight has ", weight.size(1), " input channels, the voxels ", input.channels);
  Geometry g{input.channels,
             input.rows,
             input.columns,
             weight.size(0),
             weight.size(2),
             weight.size(3),
             o.stride[0],
             o.stride[1],
             o.padding[0],
             o.padding[1],
             0,
             0};
  g.out_rows = (g.rows + 2 * g.ph - g.kh) / g.sh + 1;
  g.out_columns = (g.columns + 2 * g.pw - g.kw) / g.sw + 1;
  PNP_CHECK(g.out_rows > 0 && g.out_columns > 0, "sparse_conv2d: the output would be empty");
  if (bias.defined()) PNP_CHECK(bias.shape() == Shape{g.filters}, "sparse_conv2d: bias must be [", g.filters, "]");
  const int64_t F = g.filters, taps = g.kh * g.kw, n_cells = input.cells.numel();
  PNP_CHECK(std::is_sorted(input.cells.data(), input.cells.data() + n_cells),
            "sparse_conv2d: the cells must be sorted (as voxelize gives them)");

  // Weight as [C, KH, KW, F]: one tap's filter column is contiguous.
  Tensor<T> wt = Tensor<T>::empty({g.channels, g.kh, g.kw, F});
  {
    const T* w = weight.value().data();
    T* d = wt.data();
    for (int64_t f = 0; f < F; ++f)
      for (int64_t c = 0; c < g.channels; ++c)
        for (int64_t t = 0; t < taps; ++t) d[(c * taps + t) * F + f] = w[(f * g.channels + c) * taps + t];
  }
  Tensor<T> hwc = Tensor<T>::zeros({g.out_rows, g.out_columns, F});
  {
    T* out = hwc.data();
    const T* w = wt.data();
    const int64_t bands = std::max<int64_t>(1, std::min<int64_t>(g.out_rows, 4 * omp_get_max_threads()));
    const CellsByRow by_row = cells_by_row(input, g);
#pragma omp parallel for schedule(dynamic, 1)
    for (int64_t band = 0; band < bands; ++band) {
      const int64_t y0 = band * g.out_rows / bands, y1 = (band + 1) * g.out_rows / bands;
      // Input rows r = y sh - ph + a reach output rows [y0, y1).
      const int64_t r0 = std::max<int64_t>(0, y0 * g.sh - g.ph), r1 = std::min<int64_t>(g.rows, (y1 - 1) * g.sh - g.ph + g.kh);
      if (r0 >= r1) continue;
      for_each_tap(by_row.cells.data(), g, by_row.start[size_t(r0)], by_row.start[size_t(r1)], y0, y1,
                   [&](int64_t c, int64_t y, int64_t x, int64_t a, int64_t b) {
                     T* dst = out + (y * g.out_columns + x) * F;
                     const T* src = w + (c * taps + a * g.kw + b) * F;
#pragma omp simd
                     for (int64_t f = 0; f < F; ++f) dst[f] += src[f];
                   });
    }
  }
  Tensor<T> y;
  {
    const int64_t pixels = g.out_rows * g.out_columns;
    const T* b = bias.defined() ? bias.value().data() : nullptr;
    if (channels_last) {  // the buffer is the output: + bias in place
      y = hwc.reshape({1, g.out_rows, g.out_columns, F});
      T* dst = y.data();
#pragma omp parallel for schedule(static)
      for (int64_t p = 0; p < pixels; ++p)
        for (int64_t f = 0; f < F; ++f) dst[p * F + f] += b ? b[f] : T(0);
    } else {
      y = Tensor<T>::empty({1, F, g.out_rows, g.out_columns});
      const T* src = hwc.data();
      T* dst = y.data();
#pragma omp parallel for schedule(static)
      for (int64_t f = 0; f < F; ++f)
        for (int64_t p = 0; p < pixels; ++p) dst[f * pixels + p] = src[p * F + f] + (b ? b[f] : T(0));
    }
  }

  const OccupiedVoxels cells = input;  // shares the index buffer
  const Shape w_shape = weight.shape();
  return record_op<T>("sparse_conv2d", std::move(y), {&weight, bias.defined() ? &bias : nullptr},
                      [cells, g, w_shape, channels_last](const Tensor<T>& grad, GradSink<T>& sink) {
                        const int64_t nf = g.filters, ntaps = g.kh * g.kw, pixels = g.out_rows * g.out_columns;
                        const T* gy = grad.data();
                        if (sink.needs(1)) {
                          Tensor<T> db = Tensor<T>::zeros({nf});
                          for (int64_t f = 0; f < nf; ++f) {
                            T s = 0;
                            for (int64_t p = 0; p < pixels; ++p) s += channels_last ? gy[p * nf + f] : gy[f * pixels + p];
                            db.data()[f] = s;
                          }
                          sink.add(1, std::move(db));
                        }
                        if (!sink.needs(0)) return;
                        Tensor<T> g_hwc = channels_last ? grad : Tensor<T>::empty({g.out_rows, g.out_columns, nf});
                        const T* gh = g_hwc.data();
                        if (!channels_last) {
                          T* gt = g_hwc.data();
#pragma omp parallel for schedule(static)
                          for (int64_t p = 0; p < pixels; ++p)
                            for (int64_t f = 0; f < nf; ++f) gt[p * nf + f] = gy[f * pixels + p];
                        }
                        // Cells are sorted by channel: the cells of channel c are one range.
                        const int64_t plane = g.rows * g.columns, n = cells.cells.numel();
                        const int64_t* idx = cells.cells.data();
                        std::vector<int64_t> start(size_t(g.channels + 1), n);
                        for (int64_t c = g.channels - 1, k = n; c >= 0; --c) {
                          while (k > 0 && idx[k - 1] / plane >= c) --k;
                          start[size_t(c)] = k;
                        }
                        Tensor<T> dwt = Tensor<T>::zeros({g.channels, g.kh, g.kw, nf});
                        T* dw = dwt.data();
#pragma omp parallel for schedule(dynamic, 1)
                        for (int64_t c = 0; c < g.channels; ++c)
                          for_each_tap(cells.cells.data(), g, start[size_t(c)], start[size_t(c + 1)], 0, g.out_rows,
                                       [&](int64_t cc, int64_t oy, int64_t ox, int64_t a, int64_t b) {
                                         T* dst = dw + (cc * ntaps + a * g.kw + b) * nf;
                                         const T* src = gh + (oy * g.out_columns + ox) * nf;
#pragma omp simd
                                         for (int64_t f = 0; f < nf; ++f) dst[f] += src[f];
                                       });
                        Tensor<T> dweight = Tensor<T>::empty(w_shape);
                        T* d = dweight.data();
                        for (int64_t f = 0; f < nf; ++f)
                          for (int64_t c = 0; c < g.channels; ++c)
                            for (int64_t t = 0; t < ntaps; ++t) d[(f * g.channels + c) * ntaps + t] = dw[(c * ntaps + t) * nf + f];
                        sink.add(0, std::move(dweight));
                      });
}

template <class T>
SparseInputConv<T>::SparseInputConv(int64_t in, int64_t out, int64_t kernel, int64_t stride, Rng& rng)
    : options_(Conv2dOptions().set_stride(stride).set_padding(kernel / 2)) {
  const int64_t fan_in = in * kernel * kernel;
  Tensor<T> w = Tensor<T>::empty({out, in, kernel, kernel});
  init::kaiming_uniform(w, rng, fan_in);
  weight_ = &this->register_parameter("weight", std::move(w));
  Tensor<T> b = Tensor<T>::empty({out});
  const double bound = 1.0 / std::sqrt(double(fan_in));
  init::uniform(b, rng, -bound, bound);
  bias_ = &this->register_parameter("bias", std::move(b));
}

template <class T>
Var<T> SparseInputConv<T>::forward(const OccupiedVoxels& voxels) {
  return sparse_conv2d(voxels, *weight_, *bias_, options_);
}

template <class T>
Var<T> SparseInputConv<T>::forward_nhwc(const OccupiedVoxels& voxels) {
  return sparse_conv2d(voxels, *weight_, *bias_, options_, true);
}

template <class T>
Var<T> SparseInputConv<T>::forward_dense(const Var<T>& occupancy) {
  return conv2d(occupancy, *weight_, *bias_, options_);
}

template class SparseInputConv<float>;
template class SparseInputConv<double>;

template Var<float> sparse_conv2d(const OccupiedVoxels&, const Var<float>&, const Var<float>&, const Conv2dOptions&, bool);
template Var<double> sparse_conv2d(const OccupiedVoxels&, const Var<double>&, const Var<double>&, const Conv2dOptions&, bool);

}  // namespace pnp
