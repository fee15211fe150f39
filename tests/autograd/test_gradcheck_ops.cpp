// Every op with a backward, checked in double against central differences (gradcheck), with
// the edge cases that break kernels: broadcasting on every axis, stride 2 on odd sizes,
// padding, 1x1 kernels, dilation, groups, batch > 1, sample points on cell borders and outside
// the map. Inputs are drawn away from kinks (ReLU at 0, |x| at 0, clamp bounds, max ties,
// hinge corners, integer sample coordinates for the point gradient).
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<double>;
using T = Tensor<double>;
using Vs = std::vector<V>;

namespace {

T randn(const Shape& shape, uint64_t seed, double scale = 1.0) {
  Rng rng(seed);
  return T::normal(shape, rng, 0.0, scale);
}

T rand_range(const Shape& shape, uint64_t seed, double lo, double hi) {
  Rng rng(seed);
  return T::uniform(shape, rng, lo, hi);
}

// Moves entries within `margin` of any kink away from it.
T away_from(T t, std::initializer_list<double> kinks, double margin = 0.05) {
  for (int64_t i = 0; i < t.numel(); ++i)
    for (double k : kinks)
      if (std::abs(t[i] - k) < margin) t[i] = k + (t[i] >= k ? margin : -margin);
  return t;
}

void expect_gradcheck(const std::string& name, const GradcheckFn& fn, const std::vector<T>& inputs, GradcheckOptions options = {}) {
  const GradcheckResult r = gradcheck(name, fn, inputs, options);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.comparisons, 0) << name << ": nothing was compared";
}

}  // namespace

// ---------------------------------------------------------------- elementwise, broadcasting

TEST(GradcheckElementwise, BinaryOpsBroadcastOnEveryAxis) {
  const std::vector<std::pair<Shape, Shape>> cases = {
      {{2, 3, 4}, {2, 3, 4}}, {{2, 3, 4}, {4}},       {{2, 3, 4}, {3, 1}},    {{2, 1, 4}, {1, 3, 1}}, {{1}, {2, 3}},
      {{}, {2, 3}},           {{2, 3, 4}, {2, 1, 4}}, {{2, 3, 1}, {2, 3, 4}}, {{1, 3, 4}, {2, 1, 1}}, {{5}, {}}};
  uint64_t seed = 1;
  for (const auto& [sa, sb] : cases) {
    const T a = randn(sa, seed++), b = randn(sb, seed++);
    const T b_nonzero = away_from(rand_range(sb, seed++, -2.0, 2.0), {0.0}, 0.5);
    const std::string shapes = shape_str(sa) + " with " + shape_str(sb);
    expect_gradcheck("add " + shapes, [](const Vs& v) { return v[0] + v[1]; }, {a, b});
    expect_gradcheck("sub " + shapes, [](const Vs& v) { return v[0] - v[1]; }, {a, b});
    expect_gradcheck("mul " + shapes, [](const Vs& v) { return v[0] * v[1]; }, {a, b});
    expect_gradcheck("div " + shapes, [](const Vs& v) { return v[0] / v[1]; }, {a, b_nonzero});
    expect_gradcheck("mul swapped " + shapes, [](const Vs& v) { return v[1] * v[0]; }, {a, b});
  }
}

TEST(GradcheckElementwise, SameInputTwice) {
  expect_gradcheck("x * x + x", [](const Vs& v) { return v[0] * v[0] + v[0]; }, {randn({3, 2}, 5)});
}

TEST(GradcheckElementwise, AddN) {
  const T a = randn({2, 3, 4}, 71), b = randn({2, 3, 4}, 72), c = randn({2, 3, 4}, 73);
  expect_gradcheck("add_n of one", [](const Vs& v) { return add_n(v); }, {a});
  expect_gradcheck("add_n of three", [](const Vs& v) { return add_n(v); }, {a, b, c});
  // The sum kept away from relu's kink at 0.
  expect_gradcheck("add_n_relu", [](const Vs& v) { return add_n_relu(v); },
                   {away_from(a, {0.0}, 0.3), T::zeros({2, 3, 4}), T::zeros({2, 3, 4})});
  expect_gradcheck("add_n the same input twice",
                   [](const Vs& v) {
                     return add_n_relu(Vs{v[0], v[0], v[1]});
                   },
                   {away_from(a, {0.0}, 0.3), T::zeros({2, 3, 4})});
}

TEST(GradcheckElementwise, ScalarOps) {
  const T x = randn({2, 5}, 11);
  const T x_nonzero = away_from(rand_range({2, 5}, 12, -2, 2), {0.0}, 0.4);
  expect_gradcheck("neg", [](const Vs& v) { return -v[0]; }, {x});
  expect_gradcheck("add_scalar", [](const Vs& v) { return v[0] + 2.5; }, {x});
  expect_gradcheck("sub scalar", [](const Vs& v) { return v[0] - 2.5; }, {x});
  expect_gradcheck("mul_scalar", [](const Vs& v) { return v[0] * -1.5; }, {x});
  expect_gradcheck("div scalar", [](const Vs& v) { return v[0] / 4.0; }, {x});
  expect_gradcheck("rsub_scalar", [](const Vs& v) { return 3.0 - v[0]; }, {x});
  expect_gradcheck("rdiv_scalar", [](const Vs& v) { return 3.0 / v[0]; }, {x_nonzero});
}

TEST(GradcheckElementwise, UnaryFunctions) {
  const T x = randn({3, 4}, 21);
  const T positive = rand_range({3, 4}, 22, 0.2, 3.0);
  expect_gradcheck("exp", [](const Vs& v) { return exp(v[0]); }, {x});
  expect_gradcheck("log", [](const Vs& v) { return log(v[0]); }, {positive});
  expect_gradcheck("sqrt", [](const Vs& v) { return sqrt(v[0]); }, {positive});
  for (double p : {2.0, 3.0, 0.5, -1.5, 1.0})
    expect_gradcheck("pow " + std::to_string(p), [p](const Vs& v) { return pow(v[0], p); }, {positive});
  expect_gradcheck("pow 0", [](const Vs& v) { return pow(v[0], 0.0); }, {positive});
  expect_gradcheck("abs", [](const Vs& v) { return abs(v[0]); }, {away_from(x, {0.0})});
  expect_gradcheck("clamp", [](const Vs& v) { return clamp(v[0], -0.5, 0.7); }, {away_from(x, {-0.5, 0.7})});
  expect_gradcheck("relu", [](const Vs& v) { return relu(v[0]); }, {away_from(x, {0.0})});
  expect_gradcheck("leaky_relu", [](const Vs& v) { return leaky_relu(v[0], 0.1); }, {away_from(x, {0.0})});
  expect_gradcheck("sigmoid", [](const Vs& v) { return sigmoid(v[0]); }, {randn({3, 4}, 23, 3.0)});
  expect_gradcheck("tanh", [](const Vs& v) { return tanh(v[0]); }, {x});
  expect_gradcheck("softplus", [](const Vs& v) { return softplus(v[0]); }, {randn({3, 4}, 24, 3.0)});
  // beta 2, threshold 20: entries with 2x > 20 take the linear branch.
  T mixed = randn({3, 4}, 25);
  mixed[0] = 15.0, mixed[1] = -12.0, mixed[2] = 10.5;
  expect_gradcheck("softplus beta 2 with threshold branch", [](const Vs& v) { return softplus(v[0], 2.0, 20.0); },
                   {away_from(mixed, {10.0})});
}

// ---------------------------------------------------------------- reductions

TEST(GradcheckReduce, SumAndMean) {
  const T x = randn({2, 3, 4}, 31);
  expect_gradcheck("sum all", [](const Vs& v) { return sum(v[0]); }, {x});
  expect_gradcheck("mean all", [](const Vs& v) { return mean(v[0]); }, {x});
  for (int64_t axis : {0, 1, 2, -1})
    for (bool keep : {false, true}) {
      const std::string tag = " axis " + std::to_string(axis) + (keep ? " keepdim" : "");
      expect_gradcheck("sum" + tag, [axis, keep](const Vs& v) { return sum(v[0], axis, keep); }, {x});
      expect_gradcheck("mean" + tag, [axis, keep](const Vs& v) { return mean(v[0], axis, keep); }, {x});
    }
}

TEST(GradcheckReduce, MaxAndMinWithDistinctValues) {
  // A permutation scaled: no two entries closer than 0.1, so eps never crosses a tie.
  T x = T::empty({2, 3, 4});
  Rng rng(32);
  std::vector<double> values;
  for (int i = 0; i < 24; ++i) values.push_back(0.1 * i);
  for (int i = 23; i > 0; --i) std::swap(values[size_t(i)], values[size_t(rng.randint(0, i + 1))]);
  for (int i = 0; i < 24; ++i) x[i] = values[size_t(i)];
  expect_gradcheck("max all", [](const Vs& v) { return max(v[0]); }, {x});
  expect_gradcheck("min all", [](const Vs& v) { return min(v[0]); }, {x});
  for (int64_t axis : {0, 1, 2})
    for (bool keep : {false, true}) {
      const std::string tag = " axis " + std::to_string(axis) + (keep ? " keepdim" : "");
      expect_gradcheck("max" + tag, [axis, keep](const Vs& v) { return max(v[0], axis, keep); }, {x});
      expect_gradcheck("min" + tag, [axis, keep](const Vs& v) { return min(v[0], axis, keep); }, {x});
    }
}

// ---------------------------------------------------------------- matmul

TEST(GradcheckLinalg, Matmul) {
  expect_gradcheck("matmul 2-D", [](const Vs& v) { return matmul(v[0], v[1]); }, {randn({3, 4}, 41), randn({4, 5}, 42)});
  expect_gradcheck("matmul batched", [](const Vs& v) { return matmul(v[0], v[1]); }, {randn({2, 3, 4}, 43), randn({2, 4, 5}, 44)});
  expect_gradcheck("matmul batch x 2-D", [](const Vs& v) { return matmul(v[0], v[1]); }, {randn({2, 3, 4}, 45), randn({4, 5}, 46)});
  expect_gradcheck("matmul 2-D x batch", [](const Vs& v) { return matmul(v[0], v[1]); }, {randn({3, 4}, 47), randn({2, 4, 5}, 48)});
  expect_gradcheck("matmul two batch axes", [](const Vs& v) { return matmul(v[0], v[1]); },
                   {randn({2, 2, 3, 4}, 49), randn({2, 2, 4, 2}, 50)});
  expect_gradcheck("matmul vector-like", [](const Vs& v) { return matmul(v[0], v[1]); }, {randn({1, 6}, 51), randn({6, 1}, 52)});
}

// ---------------------------------------------------------------- shape ops

TEST(GradcheckShape, ReshapePermuteTranspose) {
  const T x = randn({2, 3, 4}, 61);
  expect_gradcheck("reshape", [](const Vs& v) { return reshape(v[0], {4, -1}); }, {x});
  expect_gradcheck("flatten", [](const Vs& v) { return flatten(v[0]); }, {x});
  expect_gradcheck("unsqueeze", [](const Vs& v) { return unsqueeze(v[0], 1); }, {x});
  expect_gradcheck("squeeze", [](const Vs& v) { return squeeze(v[0], 0); }, {randn({1, 3}, 62)});
  expect_gradcheck("permute 2,0,1", [](const Vs& v) { return permute(v[0], {2, 0, 1}); }, {x});
  expect_gradcheck("permute 1,2,0", [](const Vs& v) { return permute(v[0], {1, 2, 0}); }, {x});
  expect_gradcheck("transpose last two", [](const Vs& v) { return transpose(v[0]); }, {x});
  expect_gradcheck("transpose 0,2", [](const Vs& v) { return transpose(v[0], 0, 2); }, {x});
}

TEST(GradcheckShape, ConcatStackSlice) {
  const T a = randn({2, 3}, 71), b = randn({2, 3}, 72), c = randn({2, 1}, 73), d = randn({1, 3}, 74);
  expect_gradcheck("concat axis 0", [](const Vs& v) { return concat(Vs{v[0], v[1], v[2]}, 0); }, {a, b, d});
  expect_gradcheck("concat axis 1", [](const Vs& v) { return concat(Vs{v[0], v[1], v[2]}, 1); }, {a, c, b});
  expect_gradcheck("concat axis -1 with a repeat", [](const Vs& v) { return concat(Vs{v[0], v[0]}, -1); }, {a});
  for (int64_t axis : {0, 1, 2})
    expect_gradcheck("stack axis " + std::to_string(axis), [axis](const Vs& v) { return stack(Vs{v[0], v[1]}, axis); }, {a, b});
  const T x = randn({3, 7, 2}, 75);
  expect_gradcheck("slice step 1", [](const Vs& v) { return slice(v[0], 1, 2, 5); }, {x});
  expect_gradcheck("slice step 2", [](const Vs& v) { return slice(v[0], 1, 0, 7, 2); }, {x});
  expect_gradcheck("slice step 3 odd end", [](const Vs& v) { return slice(v[0], 1, 1, 6, 3); }, {x});
  expect_gradcheck("slice negative start", [](const Vs& v) { return slice(v[0], 0, -2, 3); }, {x});
  expect_gradcheck("slice last axis", [](const Vs& v) { return slice(v[0], -1, 1, 2); }, {x});
  expect_gradcheck("unstack axis 1, some parts unused",
                   [](const Vs& v) {
                     std::vector<V> parts = unstack(v[0], 1);
                     return parts[0] * parts[3] + parts[6];
                   },
                   {x});
  expect_gradcheck("unstack axis 0", [](const Vs& v) { return stack(unstack(v[0], 0), 2); }, {x});
}

// ---------------------------------------------------------------- index ops

TEST(GradcheckIndex, IndexSelectGatherScatter) {
  const T x = randn({4, 3, 2}, 81);
  const IndexTensor repeats = IndexTensor::from_data({5}, {3, 0, 3, 1, 3});
  expect_gradcheck("index_select axis 0 with repeats", [&](const Vs& v) { return index_select(v[0], 0, repeats); }, {x});
  const IndexTensor two = IndexTensor::from_data({2}, {2, 0});
  expect_gradcheck("index_select axis 1", [&](const Vs& v) { return index_select(v[0], 1, two); }, {x});
  expect_gradcheck("index_select empty", [&](const Vs& v) { return sum(index_select(v[0], 0, IndexTensor::empty({0}))) + sum(v[0]); }, {x});
  const IndexTensor g1 = IndexTensor::from_data({4, 2, 2}, {0, 2, 1, 1, 2, 2, 0, 0, 1, 0, 2, 1, 0, 0, 1, 2});
  expect_gradcheck("gather axis 1", [&](const Vs& v) { return gather(v[0], 1, g1); }, {x});
  const IndexTensor g0 = IndexTensor::from_data({2, 3, 1}, {3, 0, 1, 1, 1, 2});
  expect_gradcheck("gather axis 0", [&](const Vs& v) { return gather(v[0], 0, g0); }, {x});
  const T src = randn({4, 2, 2}, 82);
  expect_gradcheck("scatter_add axis 1 (repeated targets)", [&](const Vs& v) { return scatter_add(v[0], 1, g1, v[1]); }, {x, src});
  const T src0 = randn({2, 3, 1}, 83);
  expect_gradcheck("scatter_add axis 0", [&](const Vs& v) { return scatter_add(v[0], 0, g0, v[1]); }, {x, src0});
}

TEST(GradcheckIndex, WhereAndMaskedFill) {
  const T a = randn({2, 3}, 91), b = randn({2, 3}, 92), row = randn({3}, 93);
  const MaskTensor mask = MaskTensor::from_data({2, 3}, {1, 0, 0, 1, 1, 0});
  expect_gradcheck("where", [&](const Vs& v) { return where(mask, v[0], v[1]); }, {a, b});
  expect_gradcheck("where broadcast b", [&](const Vs& v) { return where(mask, v[0], v[1]); }, {a, row});
  const MaskTensor col = MaskTensor::from_data({2, 1}, {0, 1});
  expect_gradcheck("where broadcast mask", [&](const Vs& v) { return where(col, v[0], v[1]); }, {a, b});
  expect_gradcheck("masked_fill", [&](const Vs& v) { return masked_fill(v[0], mask, -7.0); }, {a});
}

// ---------------------------------------------------------------- conv2d

namespace {
void check_conv(const std::string& name, const Shape& x_shape, const Shape& w_shape, const Conv2dOptions& opt, bool bias, uint64_t seed) {
  const T x = randn(x_shape, seed), w = randn(w_shape, seed + 1, 0.5), b = randn({w_shape[0]}, seed + 2);
  if (bias)
    expect_gradcheck(
        name, [opt](const Vs& v) { return conv2d(v[0], v[1], v[2], opt); }, {x, w, b},
        GradcheckOptions{.input_names = {"x", "weight", "bias"}});
  else
    expect_gradcheck(
        name, [opt](const Vs& v) { return conv2d(v[0], v[1], V(), opt); }, {x, w}, GradcheckOptions{.input_names = {"x", "weight"}});
}
}  // namespace

TEST(GradcheckConv, StridePaddingKernelShapes) {
  check_conv("3x3 stride 1 pad 1", {1, 2, 5, 5}, {3, 2, 3, 3}, Conv2dOptions().set_padding(1), true, 101);
  check_conv("3x3 stride 2 pad 1 odd size", {1, 2, 7, 5}, {3, 2, 3, 3}, Conv2dOptions().set_stride(2).set_padding(1), true, 102);
  check_conv("3x3 stride 2 pad 0 odd size", {1, 2, 7, 7}, {2, 2, 3, 3}, Conv2dOptions().set_stride(2), true, 103);
  check_conv("1x1 stride 1", {1, 3, 4, 4}, {2, 3, 1, 1}, Conv2dOptions(), true, 104);
  check_conv("1x1 stride 2", {1, 3, 5, 5}, {2, 3, 1, 1}, Conv2dOptions().set_stride(2), true, 105);
  check_conv("batch 2", {2, 2, 5, 4}, {3, 2, 3, 3}, Conv2dOptions().set_padding(1), true, 106);
  check_conv("dilation 2 pad 2", {1, 2, 6, 6}, {2, 2, 3, 3}, Conv2dOptions().set_dilation(2).set_padding(2), true, 107);
  check_conv("groups 2", {1, 4, 5, 5}, {4, 2, 3, 3}, Conv2dOptions().set_groups(2).set_padding(1), true, 108);
  check_conv("no bias", {1, 2, 5, 5}, {3, 2, 3, 3}, Conv2dOptions().set_padding(1), false, 109);
  Conv2dOptions asym;
  asym.stride = {2, 1};
  asym.padding = {1, 0};
  check_conv("asymmetric stride and padding", {1, 2, 7, 6}, {2, 2, 3, 3}, asym, true, 110);
  check_conv("5x5 pad 2", {1, 1, 6, 6}, {2, 1, 5, 5}, Conv2dOptions().set_padding(2), true, 111);
  check_conv("2x2 kernel stride 2", {2, 2, 6, 6}, {2, 2, 2, 2}, Conv2dOptions().set_stride(2), true, 112);
}

TEST(GradcheckConv, LargerShapeByRandomProjections) {
  // numel_in * numel_out beyond the full-Jacobian limit: checked by v^T J u.
  check_conv("projection 3x3 stride 2", {2, 8, 17, 15}, {16, 8, 3, 3}, Conv2dOptions().set_stride(2).set_padding(1), true, 121);
}

// ---------------------------------------------------------------- pooling and upsampling

TEST(GradcheckPool, MaxPool) {
  // Distinct values 0.1 apart so no window has a near-tie.
  auto distinct = [](const Shape& shape, uint64_t seed) {
    T x = T::empty(shape);
    Rng rng(seed);
    std::vector<double> values;
    for (int64_t i = 0; i < x.numel(); ++i) values.push_back(0.1 * double(i));
    for (int64_t i = x.numel() - 1; i > 0; --i) std::swap(values[size_t(i)], values[size_t(rng.randint(0, i + 1))]);
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = values[size_t(i)];
    return x;
  };
  expect_gradcheck("max_pool2d k2 s2", [](const Vs& v) { return max_pool2d(v[0], 2, 2); }, {distinct({1, 2, 4, 6}, 131)});
  expect_gradcheck("max_pool2d k3 s2 p1 odd", [](const Vs& v) { return max_pool2d(v[0], 3, 2, 1); }, {distinct({1, 2, 7, 5}, 132)});
  expect_gradcheck("max_pool2d k3 s1 p1", [](const Vs& v) { return max_pool2d(v[0], 3, 1, 1); }, {distinct({1, 1, 5, 5}, 133)});
  expect_gradcheck("max_pool2d batch 2", [](const Vs& v) { return max_pool2d(v[0], 2); }, {distinct({2, 2, 4, 4}, 134)});
}

TEST(GradcheckPool, Upsample) {
  const T x = randn({2, 2, 3, 4}, 141);
  for (int64_t f : {1, 2, 3})
    expect_gradcheck("upsample_nearest x" + std::to_string(f), [f](const Vs& v) { return upsample_nearest(v[0], f); }, {x});
  for (bool ac : {false, true})
    for (int64_t f : {2, 4})
      expect_gradcheck("upsample_bilinear x" + std::to_string(f) + (ac ? " align_corners" : ""),
                       [f, ac](const Vs& v) { return upsample_bilinear(v[0], f, ac); }, {randn({2, 2, 3, 3}, 142)});
}

// ---------------------------------------------------------------- bilinear sampling

TEST(GradcheckSample, MapGradientWithBorderAndOutsidePoints) {
  const T map = randn({3, 4, 5}, 151);
  // On cell borders, on the last row/column, fully outside and partially outside.
  const T points = T::from_data({8, 2}, {1.0, 2.0, 0.0, 0.0, 4.0, 3.0, 2.5, 1.0, -0.5, 1.5, 4.5, 2.25, 7.0, 1.0, 1.3, -3.0});
  expect_gradcheck(
      "bilinear_sample wrt map", [](const Vs& v) { return bilinear_sample(v[0], v[1]); }, {map, points},
      GradcheckOptions{.input_names = {"map", "points"}, .differentiable = {true, false}});
}

TEST(GradcheckSample, PointGradientAwayFromCellBorders) {
  const T map = randn({3, 4, 5}, 152);
  // Fractional coordinates (kinks at integers stepped around), inside, near the edge and
  // partially outside (-0.5 < u < 0, W - 1 < u < W).
  // Also fully outside (-3.4, 7.3, 1.2 with v = 9.5): value and gradients are 0 there.
  const T points =
      T::from_data({10, 2}, {1.3, 2.6, 0.2, 0.7, 3.8, 2.4, 2.5, 1.5, -0.4, 1.5, 4.6, 2.25, 1.7, -0.3, -3.4, 1.2, 7.3, 2.5, 1.2, 9.5});
  expect_gradcheck(
      "bilinear_sample wrt map and points", [](const Vs& v) { return bilinear_sample(v[0], v[1]); }, {map, points},
      GradcheckOptions{.input_names = {"map", "points"}});
}

// ---------------------------------------------------------------- losses

TEST(GradcheckLoss, SmoothL1) {
  const T target = randn({3, 4}, 161);
  for (double beta : {1.0, 0.3, 0.0}) {
    T pred = randn({3, 4}, 162, 1.5);
    // Step d = pred - target away from 0 and from +-beta.
    for (int64_t i = 0; i < pred.numel(); ++i) {
      double d = pred[i] - target[i];
      for (double k : {0.0, beta, -beta})
        if (std::abs(d - k) < 0.05) d = k + (d >= k ? 0.05 : -0.05);
      pred[i] = target[i] + d;
    }
    for (Reduction r : {Reduction::Mean, Reduction::Sum, Reduction::None})
      expect_gradcheck("smooth_l1 beta " + std::to_string(beta),
                       [&target, beta, r](const Vs& v) { return smooth_l1(v[0], target, beta, r); }, {pred});
  }
}

TEST(GradcheckLoss, BinaryCrossEntropyWithLogits) {
  T x = randn({2, 5}, 171, 2.0);
  x[0] = 25.0, x[1] = -30.0;
  const T t = rand_range({2, 5}, 172, 0.0, 1.0);
  const T w = rand_range({2, 5}, 173, 0.5, 2.0);
  const MaskTensor mask = MaskTensor::from_data({2, 5}, {1, 1, 0, 1, 0, 1, 1, 1, 0, 1});
  for (Reduction r : {Reduction::Mean, Reduction::Sum, Reduction::None}) {
    expect_gradcheck("bce_with_logits weights and mask", [&, r](const Vs& v) { return bce_with_logits(v[0], t, w, mask, r); }, {x});
    expect_gradcheck("bce_with_logits plain", [&, r](const Vs& v) { return bce_with_logits(v[0], t, T(), MaskTensor(), r); }, {x});
  }
}

TEST(GradcheckLoss, SoftmaxCrossEntropy) {
  const T x = randn({5, 4}, 181, 2.0);
  const IndexTensor labels = IndexTensor::from_data({5}, {0, 3, -100, 2, 1});
  for (Reduction r : {Reduction::Mean, Reduction::Sum, Reduction::None})
    expect_gradcheck("softmax_cross_entropy", [&, r](const Vs& v) { return softmax_cross_entropy(v[0], labels, -100, r); }, {x});
}

TEST(GradcheckLoss, MaxMargin) {
  // Scores on a grid 0.13 apart: no hinge argument m - (a_i - a_j) lands near 0.
  T s = T::empty({3, 4});
  for (int64_t i = 0; i < 12; ++i) s[i] = 0.13 * double((i * 5) % 12) - 0.7;
  const IndexTensor pairs = IndexTensor::from_data({6, 2}, {0, 1, 0, 2, 3, 1, 5, 4, 11, 0, 7, 7});
  expect_gradcheck("max_margin m 0.2", [&](const Vs& v) { return max_margin(v[0], pairs, 0.2); }, {s});
  expect_gradcheck("max_margin m 1.0", [&](const Vs& v) { return max_margin(v[0], pairs, 1.0); }, {s});
  expect_gradcheck("max_margin no pairs", [&](const Vs& v) { return max_margin(v[0], IndexTensor::empty({0, 2}), 0.2) + sum(v[0]); }, {s});
}

// ---------------------------------------------------------------- a composite, as a layer would use them

TEST(GradcheckComposite, SmallNetworkThroughManyOps) {
  const T x = randn({1, 2, 6, 6}, 191), w = randn({3, 2, 3, 3}, 192, 0.4), b = randn({3}, 193);
  const T pts = T::from_data({3, 2}, {0.3, 0.6, 1.7, 2.2, 2.4, 0.1});
  expect_gradcheck(
      "conv -> tanh -> pool -> upsample -> sample -> matmul -> loss",
      [&pts](const Vs& v) {
        V h = tanh(conv2d(v[0], v[1], v[2], Conv2dOptions().set_padding(1)));  // [1, 3, 6, 6]
        V p = upsample_bilinear(max_pool2d(h, 2), 2);                          // [1, 3, 6, 6]
        V f = bilinear_sample(reshape(p, {3, 6, 6}), V(pts));                  // [3, 3]
        V s = matmul(f, transpose(f));                                         // [3, 3]
        return sum(sigmoid(s)) + mean(h * h);
      },
      {x, w, b}, GradcheckOptions{.input_names = {"x", "weight", "bias"}});
}

// ---------------------------------------------------------------- fused neural-network ops

TEST(GradcheckNN, Linear) {
  expect_gradcheck(
      "linear", [](const Vs& v) { return linear(v[0], v[1], v[2]); }, {randn({4, 5}, 201), randn({3, 5}, 202), randn({3}, 203)},
      GradcheckOptions{.input_names = {"x", "weight", "bias"}});
  expect_gradcheck("linear no bias, 3-D input", [](const Vs& v) { return linear(v[0], v[1], V()); },
                   {randn({2, 3, 5}, 204), randn({4, 5}, 205)});
}

TEST(GradcheckNN, LstmCellWithRaggedMask) {
  const MaskTensor valid = MaskTensor::from_data({3}, {1, 0, 1});
  for (bool masked : {false, true}) {
    expect_gradcheck(
        std::string("lstm_cell") + (masked ? " masked" : ""),
        [&valid, masked](const Vs& v) {
          std::vector<V> hc = lstm_cell(v[0], v[1], v[2], masked ? valid : MaskTensor());
          return concat(std::vector<V>{hc[0], hc[1] * 0.7}, 1);  // both outputs reach the loss
        },
        {randn({3, 8}, 211, 1.5), randn({3, 2}, 212), randn({3, 2}, 213)}, GradcheckOptions{.input_names = {"gates", "h_prev", "c_prev"}});
  }
  // Only h used downstream: c's gradient arrives undefined and counts as zero.
  expect_gradcheck("lstm_cell h only", [](const Vs& v) { return lstm_cell(v[0], v[1], v[2], MaskTensor())[0]; },
                   {randn({2, 12}, 214), randn({2, 3}, 215), randn({2, 3}, 216)});
}

TEST(GradcheckNN, LstmSequenceRaggedAndFull) {
  for (bool ragged : {true, false}) {
    const IndexTensor lengths = ragged ? IndexTensor::from_data({3}, {4, 1, 0}) : IndexTensor();
    expect_gradcheck(
        std::string("lstm_sequence") + (ragged ? " ragged (lengths 4, 1, 0)" : " full"),
        [&lengths](const Vs& v) {
          std::vector<V> r = lstm_sequence(v[0], v[1], v[2], lengths);
          return concat(std::vector<V>{reshape(r[0], {3, 8}), r[1] * 0.5, r[2] * 0.3}, 1);
        },
        {randn({3, 4, 8}, 241, 1.2), randn({8, 2}, 242, 0.7), randn({8}, 243)}, GradcheckOptions{.input_names = {"xw", "w_hh", "b_hh"}});
  }
  // Only the outputs used (last states unused: their gradients arrive undefined).
  expect_gradcheck("lstm_sequence outputs only", [](const Vs& v) { return lstm_sequence(v[0], v[1], v[2], IndexTensor())[0]; },
                   {randn({2, 3, 12}, 244), randn({12, 3}, 245, 0.5), randn({12}, 246)});
}

TEST(GradcheckNN, BatchNormTrainAndEval) {
  for (bool training : {true, false}) {
    const std::string mode = training ? " train" : " eval";
    expect_gradcheck(
        "batch_norm2d" + mode,
        [training](const Vs& v) {
          T rm = T::zeros({3}), rv = T::ones({3});
          rm[1] = 0.3, rv[2] = 2.0;
          return batch_norm2d(v[0], v[1], v[2], rm, rv, training, 0.1, 1e-5);
        },
        {randn({2, 3, 3, 2}, 221), randn({3}, 222), randn({3}, 223)}, GradcheckOptions{.input_names = {"x", "weight", "bias"}});
    expect_gradcheck("batch_norm2d no affine" + mode,
                     [training](const Vs& v) {
                       T rm = T::zeros({2}), rv = T::ones({2});
                       return batch_norm2d(v[0], V(), V(), rm, rv, training, 0.1, 1e-5);
                     },
                     {randn({3, 2, 2, 2}, 224)});
  }
}

TEST(GradcheckNN, GroupNorm) {
  for (int64_t groups : {1, 2, 4})
    expect_gradcheck(
        "group_norm groups " + std::to_string(groups), [groups](const Vs& v) { return group_norm(v[0], groups, v[1], v[2], 1e-5); },
        {randn({2, 4, 3, 2}, 231), randn({4}, 232), randn({4}, 233)}, GradcheckOptions{.input_names = {"x", "weight", "bias"}});
  expect_gradcheck("group_norm 3-D input, no affine", [](const Vs& v) { return group_norm(v[0], 3, V(), V(), 1e-5); },
                   {randn({2, 6, 5}, 234)});
}
