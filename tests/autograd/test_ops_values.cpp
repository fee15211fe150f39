// Forward values on hand-computable cases, float kernels against the double path (which the
// gradient checks and PyTorch references prove), and the errors bad input must raise.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<double>;
using T = Tensor<double>;

namespace {
void expect_error_contains(const std::function<void()>& f, std::initializer_list<std::string> needles) {
  try {
    f();
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    for (const auto& n : needles) EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what();
  }
}

// Runs under PoisonGuard: an output or gradient entry the float kernels never write is NaN and fails.
template <class F>
void expect_float_matches_double(const std::string& name, F op, const std::vector<T>& inputs, double tol = 2e-5) {
  PoisonGuard poison;
  std::vector<Var<double>> vd;
  std::vector<Var<float>> vf;
  for (const T& t : inputs) {
    vd.emplace_back(t, true);
    vf.emplace_back(t.cast<float>(), true);
  }
  // One backward consumes its tape, so each precision records on a tape of its own.
  Var<double> yd;
  {
    TapeScope scope;
    yd = op(vd);
    Rng rng(5);
    yd.backward(T::normal(yd.shape(), rng));
  }
  Var<float> yf;
  {
    TapeScope scope;
    yf = op(vf);
    Rng rng(5);
    yf.backward(T::normal(yf.shape(), rng).cast<float>());
  }
  ASSERT_EQ(yd.shape(), yf.shape()) << name;
  double scale = 1e-6;
  for (int64_t i = 0; i < yd.numel(); ++i) scale = std::max(scale, std::abs(yd.value()[i]));
  for (int64_t i = 0; i < yd.numel(); ++i) ASSERT_NEAR(yf.value()[i], yd.value()[i], tol * scale) << name << " output " << i;
  for (size_t k = 0; k < inputs.size(); ++k) {
    ASSERT_EQ(vd[k].has_grad(), vf[k].has_grad()) << name << ": input " << k << " gets a gradient in one precision only";
    if (!vd[k].has_grad()) continue;  // the input does not reach the output (e.g. h_prev of an all-valid LSTM cell)
    const T& gd = vd[k].grad();
    const Tensor<float>& gf = vf[k].grad();
    double gs = 1e-6;
    for (int64_t i = 0; i < gd.numel(); ++i) gs = std::max(gs, std::abs(gd[i]));
    for (int64_t i = 0; i < gd.numel(); ++i) ASSERT_NEAR(gf[i], gd[i], tol * gs) << name << " grad of input " << k << " at " << i;
  }
}
}  // namespace

TEST(OpsValues, BroadcastArithmetic) {
  V a(T::from_data({2, 3}, {1, 2, 3, 4, 5, 6}));
  V b(T::from_data({3}, {10, 20, 30}));
  V c(T::from_data({2, 1}, {100, 200}));
  const T s = (a + b).value();
  EXPECT_EQ(s.to_vector(), (std::vector<double>{11, 22, 33, 14, 25, 36}));
  const T d = (a * c - b).value();
  EXPECT_EQ(d.to_vector(), (std::vector<double>{90, 180, 270, 790, 980, 1170}));
  EXPECT_DOUBLE_EQ((a / c).value()[5], 6.0 / 200.0);
}

TEST(OpsValues, ReductionsAndActivations) {
  V x(T::from_data({2, 3}, {1, -2, 3, -4, 5, -6}));
  EXPECT_DOUBLE_EQ(sum(x).item(), -3);
  EXPECT_DOUBLE_EQ(mean(x).item(), -0.5);
  EXPECT_EQ(sum(x, 0).value().to_vector(), (std::vector<double>{-3, 3, -3}));
  EXPECT_EQ(sum(x, 1, true).value().shape(), (Shape{2, 1}));
  EXPECT_EQ(max(x, 1).value().to_vector(), (std::vector<double>{3, 5}));
  EXPECT_EQ(min(x, 0).value().to_vector(), (std::vector<double>{-4, -2, -6}));
  EXPECT_DOUBLE_EQ(max(x).item(), 5);
  EXPECT_EQ(argmax(x.value(), 1).to_vector(), (std::vector<int64_t>{2, 1}));
  EXPECT_EQ(relu(x).value().to_vector(), (std::vector<double>{1, 0, 3, 0, 5, 0}));
  EXPECT_DOUBLE_EQ(leaky_relu(x, 0.1).value()[1], -0.2);
  EXPECT_DOUBLE_EQ(clamp(x, -1, 2).value()[2], 2);
  EXPECT_NEAR(sigmoid(V(T::from_data({2}, {0, -800}))).value()[1], 0.0, 1e-300);
  EXPECT_DOUBLE_EQ(sigmoid(V(T::from_data({1}, {0}))).item(), 0.5);
  EXPECT_NEAR(softplus(V(T::from_data({1}, {0}))).item(), std::log(2.0), 1e-15);
  EXPECT_DOUBLE_EQ(softplus(V(T::from_data({1}, {50}))).item(), 50);
}

TEST(OpsValues, ShapeAndIndexOps) {
  V x(T::arange(0.0, 6.0, 1.0).reshape({2, 3}));
  EXPECT_EQ(transpose(x).value().to_vector(), (std::vector<double>{0, 3, 1, 4, 2, 5}));
  EXPECT_EQ(concat(std::vector<V>{x, x}, 0).value().shape(), (Shape{4, 3}));
  EXPECT_EQ(concat(std::vector<V>{x, x}, 1).value().to_vector(), (std::vector<double>{0, 1, 2, 0, 1, 2, 3, 4, 5, 3, 4, 5}));
  EXPECT_EQ(stack(std::vector<V>{x, x}, 2).value().shape(), (Shape{2, 3, 2}));
  EXPECT_EQ(slice(x, 1, 0, 3, 2).value().to_vector(), (std::vector<double>{0, 2, 3, 5}));
  EXPECT_EQ(index_select(x, 1, IndexTensor::from_data({3}, {2, 2, 0})).value().to_vector(), (std::vector<double>{2, 2, 0, 5, 5, 3}));
  EXPECT_EQ(gather(x, 1, IndexTensor::from_data({2, 1}, {1, 2})).value().to_vector(), (std::vector<double>{1, 5}));
  V base(T::zeros({2, 3}));
  V src(T::ones({2, 2}));
  EXPECT_EQ(scatter_add(base, 1, IndexTensor::from_data({2, 2}, {0, 0, 2, 1}), src).value().to_vector(),
            (std::vector<double>{2, 0, 0, 0, 1, 1}));
  const MaskTensor m = MaskTensor::from_data({2, 3}, {1, 0, 1, 0, 0, 1});
  EXPECT_EQ(where(m, x, V(T::full({}, -1.0))).value().to_vector(), (std::vector<double>{0, -1, 2, -1, -1, 5}));
  EXPECT_EQ(nonzero(m).to_vector(), (std::vector<int64_t>{0, 2, 5}));
}

TEST(OpsValues, ConvPoolUpsampleSampleByHand) {
  // 3x3 ones kernel over a 3x3 ramp with padding 1: the centre sums everything.
  V x(T::arange(0.0, 9.0, 1.0).reshape({1, 1, 3, 3}));
  V w(T::ones({1, 1, 3, 3}));
  const T y = conv2d(x, w, V(T::from_data({1}, {0.5})), Conv2dOptions().set_padding(1)).value();
  EXPECT_DOUBLE_EQ(y.at({0, 0, 1, 1}), 36.5);
  EXPECT_DOUBLE_EQ(y.at({0, 0, 0, 0}), 0 + 1 + 3 + 4 + 0.5);
  EXPECT_EQ(max_pool2d(x, 2, 1).value().to_vector(), (std::vector<double>{4, 5, 7, 8}));
  EXPECT_EQ(upsample_nearest(x, 2).value().at({0, 0, 3, 5}), 5);
  const T up = upsample_bilinear(x, 2, true).value();  // corners preserved with align_corners
  EXPECT_DOUBLE_EQ(up.at({0, 0, 5, 5}), 8);
  EXPECT_DOUBLE_EQ(up.at({0, 0, 0, 0}), 0);
  V map(T::arange(0.0, 9.0, 1.0).reshape({1, 3, 3}));  // value = 3 row + col
  const T s = bilinear_sample(map, V(T::from_data({4, 2}, {0.5, 0.5, 2, 1, 2.5, 1, -5, 0}))).value();
  EXPECT_DOUBLE_EQ(s[0], 2.0);  // between 0, 1, 3, 4
  EXPECT_DOUBLE_EQ(s[1], 5.0);  // exactly on cell (row 1, col 2)
  EXPECT_DOUBLE_EQ(s[2], 2.5);  // half outside: 0.5 * 5 + 0.5 * 0
  EXPECT_DOUBLE_EQ(s[3], 0.0);  // fully outside
}

TEST(OpsValues, FloatKernelsMatchDouble) {
  Rng rng(77);
  auto r = [&](const Shape& s) { return T::normal(s, rng); };
  expect_float_matches_double("conv2d 3x3 s1", [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_padding(1)); },
                              {r({2, 16, 21, 19}), r({32, 16, 3, 3}), r({32})});
  expect_float_matches_double("conv2d 3x3 s2 odd",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_stride(2).set_padding(1)); },
                              {r({1, 24, 33, 31}), r({40, 24, 3, 3}), r({40})});
  // Channel and filter counts that are not multiples of 8 beside ones that are, rows wider than
  // 8 pixels: the NHWC copies' register transposes and their scalar remainders (conv_f32.cpp).
  expect_float_matches_double("conv2d 3x3 s2, 12 channels, 20 filters",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_stride(2).set_padding(1)); },
                              {r({1, 12, 34, 37}), r({20, 12, 3, 3}), r({20})});
  expect_float_matches_double("conv2d 3x3 s1, 12 channels, 20 filters",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_padding(1)); },
                              {r({1, 12, 18, 27}), r({20, 12, 3, 3}), r({20})});
  expect_float_matches_double("conv2d 1x1", [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions()); },
                              {r({1, 64, 12, 12}), r({48, 64, 1, 1}), r({48})});
  expect_float_matches_double("conv2d groups",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_groups(4).set_padding(1)); },
                              {r({1, 16, 9, 9}), r({8, 4, 3, 3}), r({8})});
  expect_float_matches_double("conv2d dilation 2",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_dilation(2).set_padding(1)); },
                              {r({1, 8, 17, 15}), r({16, 8, 3, 3}), r({16})});
  Conv2dOptions asym;
  asym.stride = {2, 3};
  asym.padding = {1, 0};
  expect_float_matches_double("conv2d stride 2x3 pad 1x0", [asym](const auto& v) { return conv2d(v[0], v[1], v[2], asym); },
                              {r({2, 6, 19, 23}), r({10, 6, 3, 3}), r({10})});
  expect_float_matches_double("conv2d stride 1 pad 0", [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions()); },
                              {r({1, 5, 12, 11}), r({7, 5, 3, 3}), r({7})});
  expect_float_matches_double("conv2d pad larger than kernel",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_padding(3)); },
                              {r({1, 3, 6, 7}), r({4, 3, 3, 3}), r({4})});
  expect_float_matches_double("conv2d 2x2 stride 2 on odd",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_stride(2)); },
                              {r({1, 4, 9, 7}), r({6, 4, 2, 2}), r({6})});
  expect_float_matches_double("conv2d stride 4 kernel 3 (phases without taps)",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_stride(4)); },
                              {r({1, 3, 13, 13}), r({5, 3, 3, 3}), r({5})});
  expect_float_matches_double("conv2d 5x5 stride 2 pad 2 batch 2",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_stride(2).set_padding(2)); },
                              {r({2, 4, 15, 16}), r({8, 4, 5, 5}), r({8})});
  expect_float_matches_double("conv2d narrow rows (wo < panel width)",
                              [](const auto& v) { return conv2d(v[0], v[1], v[2], Conv2dOptions().set_padding(1)); },
                              {r({1, 8, 40, 5}), r({8, 8, 3, 3}), r({8})});
  // The fused NN ops at sizes above their threading thresholds (the float training paths).
  expect_float_matches_double("linear", [](const auto& v) { return linear(v[0], v[1], v[2]); }, {r({300, 64}), r({48, 64}), r({48})});
  expect_float_matches_double("lstm_cell masked",
                              [](const auto& v) {
                                MaskTensor valid = MaskTensor::ones({64});
                                valid[3] = valid[40] = 0;
                                auto hc = lstm_cell(v[0], v[1], v[2], valid);
                                return concat(std::vector<std::decay_t<decltype(hc[0])>>{hc[0], hc[1]}, 1);
                              },
                              {r({64, 4 * 96}), r({64, 96}), r({64, 96})});
  expect_float_matches_double(
      "lstm_sequence ragged",
      [](const auto& v) {
        const IndexTensor lengths = IndexTensor::from_data({40}, std::vector<int64_t>(40, 5));
        return lstm_sequence(v[0], v[1], v[2], lengths)[0];
      },
      {r({40, 7, 4 * 32}), r({4 * 32, 32}), r({4 * 32})}, 1e-4);
  expect_float_matches_double(
      "batch_norm2d train",
      [](const auto& v) {
        using S = typename std::decay_t<decltype(v[0])>::Scalar;
        Tensor<S> rm = Tensor<S>::zeros({16}), rv = Tensor<S>::ones({16});
        return batch_norm2d(v[0], v[1], v[2], rm, rv, true, 0.1, 1e-5);
      },
      {r({2, 16, 33, 35}), r({16}), r({16})}, 1e-4);
  expect_float_matches_double(
      "group_norm", [](const auto& v) { return group_norm(v[0], 4, v[1], v[2], 1e-5); }, {r({2, 16, 33, 35}), r({16}), r({16})}, 1e-4);
  expect_float_matches_double("tanh via lstm small values",
                              [](const auto& v) { return lstm_cell(v[0] * 1e-3, v[1], v[2], MaskTensor())[0]; },
                              {r({8, 16}), r({8, 4}), r({8, 4})});
  expect_float_matches_double("matmul batched", [](const auto& v) { return matmul(v[0], v[1]); }, {r({3, 70, 50}), r({3, 50, 90})});
  expect_float_matches_double("matmul shared rhs", [](const auto& v) { return matmul(v[0], v[1]); }, {r({4, 33, 65}), r({65, 17})});
}

TEST(OpsValues, ShapeErrorsNameOpAndShapes) {
  V a(T::zeros({2, 3})), b(T::zeros({4}));
  expect_error_contains([&] { a + b; }, {"add", "[2, 3]", "[4]"});
  expect_error_contains([&] { matmul(a, a); }, {"matmul", "[2, 3]"});
  expect_error_contains([&] { concat(std::vector<V>{a, V(T::zeros({3, 2}))}, 0); }, {"concat", "[3, 2]", "[2, 3]"});
  expect_error_contains([&] { conv2d(V(T::zeros({1, 3, 5, 5})), V(T::zeros({2, 4, 3, 3})), V()); }, {"conv2d", "[1, 3, 5, 5]"});
  expect_error_contains([&] { index_select(a, 0, IndexTensor::from_data({1}, {2})); }, {"index_select", "index 2"});
  expect_error_contains([&] { gather(a, 1, IndexTensor::from_data({2, 1}, {0, 7})); }, {"gather", "index 7"});
  expect_error_contains([&] { smooth_l1(a, T::zeros({3, 2})); }, {"smooth_l1", "[2, 3]", "[3, 2]"});
  expect_error_contains([&] { softmax_cross_entropy(a, IndexTensor::from_data({2}, {0, 5})); }, {"label 5"});
  expect_error_contains([&] { max_margin(b, IndexTensor::from_data({1, 2}, {0, 9}), 0.2); }, {"max_margin", "(0, 9)"});
  expect_error_contains([&] { bilinear_sample(a, V(T::zeros({1, 2}))); }, {"bilinear_sample", "[C, H, W]"});
  expect_error_contains([&] { reshape(a, {5}); }, {"reshape", "[2, 3]", "[5]"});
}
