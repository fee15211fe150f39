// The Winograd F(2x2, 3x3) convolutions of the float fast path (autograd/ops/conv_winograd.cpp):
// forward, dX and dW against double-precision conv2d within a few times the direct float path's
// own error, in both layouts and at every padding and edge-tile case; the same results whatever
// the thread count; which geometries take it.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "autograd/autograd.h"
#include "autograd/gemm_kernel.h"
#include "autograd/ops/conv_kernels.h"

using namespace pnp;

namespace {

struct Case {
  const char* name;
  Shape x, w;  // NCHW, [F, C, 3, 3]
  int64_t padding;
};

std::vector<Case> cases() {
  return {{"32 -> 32, 16 x 16, padding 1", {1, 32, 16, 16}, {32, 32, 3, 3}, 1},
          {"odd sizes, edge tiles", {1, 32, 17, 19}, {48, 32, 3, 3}, 1},
          {"no padding", {1, 48, 19, 18}, {32, 48, 3, 3}, 0},
          {"padding 2", {1, 32, 15, 16}, {32, 32, 3, 3}, 2},
          {"padding 3 (dX at padding -1)", {1, 32, 16, 17}, {32, 32, 3, 3}, 3},
          {"batch 2, 64 -> 80", {2, 64, 18, 17}, {80, 64, 3, 3}, 1},
          {"many blocks of tiles, a partial last one", {1, 64, 45, 51}, {48, 64, 3, 3}, 1}};
}

template <class S>
Tensor<S> randn(const Shape& shape, uint64_t seed, double scale = 1.0) {
  Rng rng(seed);
  return Tensor<double>::normal(shape, rng, 0.0, scale).cast<float>().template cast<S>();  // float values in either type
}

// y and the gradients of sum(y * r) for x, w, b, all as double NCHW tensors.
template <class S>
std::vector<Tensor<double>> run(const Case& c, bool nhwc) {
  TapeScope scope;
  Var<S> x = Var<S>::parameter(randn<S>(c.x, 1)), w = Var<S>::parameter(randn<S>(c.w, 2, 0.1)),
         b = Var<S>::parameter(randn<S>({c.w[0]}, 3));
  const Conv2dOptions o = Conv2dOptions().set_padding(c.padding);
  Var<S> y = nhwc ? nhwc_to_nchw(conv2d_nhwc(nchw_to_nhwc(x), w, b, o)) : conv2d(x, w, b, o);
  const Var<S> r(randn<S>(y.shape(), 4));
  sum(y * r).backward();
  return {y.value().template cast<double>(), x.grad().template cast<double>(), w.grad().template cast<double>(),
          b.grad().template cast<double>()};
}

double max_abs_diff(const Tensor<double>& a, const Tensor<double>& b) {
  double m = 0;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::abs(a.data()[i] - b.data()[i]));
  return m;
}

bool same_bits(const Tensor<float>& a, const Tensor<float>& b) {
  return a.shape() == b.shape() && std::equal(a.data(), a.data() + a.numel(), b.data());
}

// Restores the default (on) when a test ends, pass or fail.
struct WinogradSwitch {
  explicit WinogradSwitch(bool on) { set_conv2d_winograd(on); }
  ~WinogradSwitch() { set_conv2d_winograd(true); }
};

ConvGeometry geometry(int64_t c, int64_t f, int64_t h, int64_t w, int64_t k, int64_t stride, int64_t pad = -1, int64_t n = 1) {
  if (pad < 0) pad = k / 2;
  const int64_t ho = (h + 2 * pad - k) / stride + 1, wo = (w + 2 * pad - k) / stride + 1;
  ConvGeometry g{n, c, h, w, f, k, k, ho, wo, stride, stride, pad, pad, 1, 1, 1, c, f};
  return g;
}

ConvGeometry geometry(const Case& c) { return geometry(c.x[1], c.w[0], c.x[2], c.x[3], 3, 1, c.padding, c.x[0]); }

}  // namespace

TEST(Winograd, TakesTheStrideOneThreeByThreeConvolutions) {
  if (!sgemm_kernel_available()) GTEST_SKIP() << "no AVX-512 SGEMM kernel on this CPU: the float convolutions run the Eigen path";
  EXPECT_TRUE(conv2d_winograd_applies(geometry(128, 128, 80, 80, 3, 1)));
  EXPECT_TRUE(conv2d_winograd_applies(geometry(32, 48, 16, 16, 3, 1)));
  EXPECT_FALSE(conv2d_winograd_applies(geometry(128, 128, 80, 80, 3, 2))) << "stride 2";
  EXPECT_FALSE(conv2d_winograd_applies(geometry(128, 128, 80, 80, 1, 1))) << "1x1";
  EXPECT_FALSE(conv2d_winograd_applies(geometry(24, 128, 80, 80, 3, 1))) << "channels not a multiple of 16";
  EXPECT_FALSE(conv2d_winograd_applies(geometry(16, 16, 80, 80, 3, 1))) << "too few channels to pay";
  EXPECT_FALSE(conv2d_winograd_applies(geometry(64, 64, 8, 8, 3, 1))) << "too few pixels to pay";
  ConvGeometry dilated = geometry(64, 64, 40, 40, 3, 1);
  dilated.dh = dilated.dw = 2;
  EXPECT_FALSE(conv2d_winograd_applies(dilated));
  EXPECT_FALSE(conv2d_winograd_applies(geometry(64, 64, 40, 40, 3, 1, 1, 0))) << "an empty batch";
  for (const Case& c : cases()) EXPECT_TRUE(conv2d_winograd_applies(geometry(c))) << c.name;
  const WinogradSwitch off(false);
  EXPECT_FALSE(conv2d_winograd_applies(geometry(128, 128, 80, 80, 3, 1))) << "turned off";
}

TEST(Winograd, MatchesDoubleWithinAFewTimesTheDirectError) {
  if (!sgemm_kernel_available()) GTEST_SKIP() << "no AVX-512 SGEMM kernel on this CPU: the float convolutions run the Eigen path";
  const char* names[] = {"y", "dx", "dw", "db"};
  for (const Case& c : cases()) {
    SCOPED_TRACE(c.name);
    const std::vector<Tensor<double>> exact = run<double>(c, false);
    std::vector<Tensor<double>> direct;
    {
      const WinogradSwitch off(false);
      direct = run<float>(c, true);
    }
    ASSERT_TRUE(conv2d_winograd_applies(geometry(c))) << "the case must take the Winograd path";
    for (bool nhwc : {true, false}) {
      const std::vector<Tensor<double>> wino = run<float>(c, nhwc);
      EXPECT_GT(max_abs_diff(wino[0], direct[0]), 0.0) << "y: the same bits as the direct path, so Winograd did not run";
      EXPECT_GT(max_abs_diff(wino[2], direct[2]), 0.0) << "dw: the same bits as the direct path, so Winograd did not run";
      for (size_t k = 0; k < 4; ++k) {
        const double scale = max_abs_diff(exact[k], Tensor<double>::zeros(exact[k].shape()));
        const double err = max_abs_diff(wino[k], exact[k]), direct_err = max_abs_diff(direct[k], exact[k]);
        EXPECT_LT(err, 4 * direct_err + 1e-6 * scale) << names[k] << (nhwc ? " NHWC" : " NCHW") << ": Winograd error " << err << ", direct "
                                                      << direct_err << ", largest value " << scale;
        EXPECT_LT(err, 1e-5 * scale) << names[k];
        if (nhwc)
          std::printf("%-32s %-2s Winograd error %.2e, direct %.2e (largest value %.2e)\n", c.name, names[k], err, direct_err, scale);
      }
    }
  }
}

TEST(Winograd, LayoutsGiveTheSameBits) {
  if (!sgemm_kernel_available()) GTEST_SKIP() << "no AVX-512 SGEMM kernel on this CPU: the float convolutions run the Eigen path";
  for (const Case& c : cases()) {
    SCOPED_TRACE(c.name);
    const std::vector<Tensor<double>> a = run<float>(c, true), b = run<float>(c, false);
    for (size_t k = 0; k < 3; ++k) EXPECT_EQ(max_abs_diff(a[k], b[k]), 0.0) << k;
  }
}

TEST(Winograd, DoesNotDependOnTheThreadCount) {
  if (!sgemm_kernel_available()) GTEST_SKIP() << "no AVX-512 SGEMM kernel on this CPU: the float convolutions run the Eigen path";
  const Tensor<float> x = randn<float>({1, 45, 51, 64}, 5), w = randn<float>({48, 64, 3, 3}, 6, 0.1);  // many blocks of tiles
  auto once = [&](int threads) {
    omp_set_num_threads(threads);
    TapeScope scope;
    Var<float> xv = Var<float>::parameter(x.clone()), wv = Var<float>::parameter(w.clone());
    Var<float> y = conv2d_nhwc(xv, wv, Var<float>(), Conv2dOptions().set_padding(1));
    sum(y * y).backward();
    return std::vector<Tensor<float>>{y.value().clone(), xv.grad().clone(), wv.grad().clone()};
  };
  const int saved = omp_get_max_threads();
  const auto one = once(1), two = once(2), three = once(3);
  omp_set_num_threads(saved);
  for (size_t k = 0; k < one.size(); ++k) {
    EXPECT_TRUE(same_bits(one[k], two[k])) << k;
    EXPECT_TRUE(same_bits(one[k], three[k])) << k;
  }
}
