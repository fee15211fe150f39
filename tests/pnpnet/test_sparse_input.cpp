// The sparse input layer equals the dense convolution of the occupancy grid, forward and weight
// gradient (double to 1e-12, float to float rounding), passes gradcheck, gives the same bits
// channels-last, and does not depend on the thread count.
#include <gtest/gtest.h>
#include <omp.h>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "common/voxels.h"
#include "pnpnet/sparse_input.h"

using namespace pnp;
using pnp::testing::random_voxels;

namespace {

template <class T>
Tensor<T> cast(const Tensor<float>& t) {
  Tensor<T> out = Tensor<T>::empty(t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) out.data()[i] = T(t.data()[i]);
  return out;
}

// Forward and weight / bias gradients (of sum(y * r)) of the sparse and of the dense convolution.
template <class T>
void compare(const OccupiedVoxels& v, int64_t filters, int64_t kernel, int64_t stride, int64_t padding, double tol) {
  Rng rng(11);
  const Tensor<T> w0 = Tensor<T>::normal({filters, v.channels, kernel, kernel}, rng, 0, 1);
  const Tensor<T> b0 = Tensor<T>::normal({filters}, rng, 0, 1);
  const Conv2dOptions o = Conv2dOptions().set_stride(stride).set_padding(padding);
  Var<T> ws = Var<T>::parameter(w0.clone()), bs = Var<T>::parameter(b0.clone());
  Var<T> wd = Var<T>::parameter(w0.clone()), bd = Var<T>::parameter(b0.clone());
  const Var<T> dense_input(cast<T>(v.dense()).reshape({1, v.channels, v.rows, v.columns}));
  const Var<T> ys = sparse_conv2d(v, ws, bs, o);
  const Var<T> yd = conv2d(dense_input, wd, bd, o);
  ASSERT_EQ(ys.shape(), yd.shape());
  for (int64_t i = 0; i < ys.numel(); ++i) ASSERT_NEAR(ys.value().data()[i], yd.value().data()[i], tol) << "output " << i;
  const Var<T> r(Tensor<T>::normal(ys.shape(), rng, 0, 1));
  (sum(ys * r) + sum(yd * r)).backward();  // one backward: it consumes the whole tape
  for (int64_t i = 0; i < w0.numel(); ++i) ASSERT_NEAR(ws.grad().data()[i], wd.grad().data()[i], tol * 10) << "weight grad " << i;
  for (int64_t i = 0; i < b0.numel(); ++i) ASSERT_NEAR(bs.grad().data()[i], bd.grad().data()[i], tol * 10) << "bias grad " << i;
}

}  // namespace

TEST(SparseInput, EqualsTheDenseConvolutionInDouble) {
  const OccupiedVoxels v = random_voxels(6, 11, 13, 0.08, 1);
  for (int64_t kernel : {1, 3})
    for (int64_t stride : {1, 2})
      for (int64_t padding : {0, 1}) {
        SCOPED_TRACE(::testing::Message() << "kernel " << kernel << " stride " << stride << " padding " << padding);
        compare<double>(v, 5, kernel, stride, padding, 1e-12);
      }
}

TEST(SparseInput, EqualsTheDenseConvolutionInFloat) {
  const OccupiedVoxels v = random_voxels(20, 40, 36, 0.03, 2);
  compare<float>(v, 32, 3, 2, 1, 1e-4);
  compare<float>(v, 16, 3, 1, 1, 1e-4);
}

TEST(SparseInput, EmptyAndFullGrids) {
  OccupiedVoxels empty = random_voxels(3, 5, 5, 0.0, 3);
  ASSERT_EQ(empty.cells.numel(), 0);
  compare<double>(empty, 4, 3, 1, 1, 1e-12);
  compare<double>(random_voxels(3, 5, 5, 1.1, 3), 4, 3, 2, 1, 1e-12);
}

TEST(SparseInput, Gradcheck) {
  const OccupiedVoxels v = random_voxels(4, 7, 6, 0.15, 4);
  Rng rng(5);
  GradcheckOptions options;
  options.input_names = {"weight", "bias"};
  const GradcheckResult r = gradcheck(
      "sparse_conv2d",
      [&](const std::vector<Var<double>>& in) { return sparse_conv2d(v, in[0], in[1], Conv2dOptions().set_stride(2).set_padding(1)); },
      {Tensor<double>::normal({3, 4, 3, 3}, rng, 0, 1), Tensor<double>::normal({3}, rng, 0, 1)}, options);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.comparisons, 0);
}

TEST(SparseInput, ChannelsLastIsThePermutedOutputBitForBit) {
  const OccupiedVoxels v = random_voxels(10, 30, 26, 0.05, 8);
  Rng rng(9);
  const Tensor<float> w0 = Tensor<float>::normal({12, 10, 3, 3}, rng, 0, 1), b0 = Tensor<float>::normal({12}, rng, 0, 1);
  const Conv2dOptions o = Conv2dOptions().set_stride(2).set_padding(1);
  Var<float> w1 = Var<float>::parameter(w0.clone()), b1 = Var<float>::parameter(b0.clone());
  Var<float> w2 = Var<float>::parameter(w0.clone()), b2 = Var<float>::parameter(b0.clone());
  const Var<float> nchw = sparse_conv2d(v, w1, b1, o), nhwc = sparse_conv2d(v, w2, b2, o, true);
  ASSERT_EQ(nhwc.shape(), (Shape{1, 15, 13, 12}));
  const Tensor<float> permuted = permute_tensor(nhwc.value(), {0, 3, 1, 2});
  EXPECT_TRUE(std::equal(permuted.data(), permuted.data() + permuted.numel(), nchw.value().data()));
  const Tensor<float> r = Tensor<float>::normal(nchw.shape(), rng, 0, 1);
  (sum(nchw * Var<float>(r)) + sum(nhwc * Var<float>(permute_tensor(r, {0, 2, 3, 1})))).backward();
  EXPECT_TRUE(std::equal(w1.grad().data(), w1.grad().data() + w0.numel(), w2.grad().data()));
  EXPECT_TRUE(std::equal(b1.grad().data(), b1.grad().data() + b0.numel(), b2.grad().data()));
}

TEST(SparseInput, DoesNotDependOnTheThreadCount) {
  const OccupiedVoxels v = random_voxels(12, 64, 64, 0.02, 6);
  Rng rng(7);
  const Tensor<float> w0 = Tensor<float>::normal({16, 12, 3, 3}, rng, 0, 1);
  const Conv2dOptions o = Conv2dOptions().set_stride(2).set_padding(1);
  auto run = [&](int threads, Tensor<float>& y, Tensor<float>& dw) {
    omp_set_num_threads(threads);
    Var<float> w = Var<float>::parameter(w0.clone());
    const Var<float> out = sparse_conv2d(v, w, Var<float>(), o);
    y = out.value().clone();
    sum(out * out).backward();
    dw = w.grad().clone();
  };
  const int saved = omp_get_max_threads();
  Tensor<float> y1, y2, d1, d2;
  run(1, y1, d1);
  run(2, y2, d2);
  omp_set_num_threads(saved);
  EXPECT_TRUE(std::equal(y1.data(), y1.data() + y1.numel(), y2.data()));
  EXPECT_TRUE(std::equal(d1.data(), d1.data() + d1.numel(), d2.data()));
}
