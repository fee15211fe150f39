// The channels-last ops (autograd/ops/channels_last.h, conv2d_nhwc): gradient checks in double,
// and each equal to its NCHW op on permuted tensors: conv2d_nhwc's float forward, dX and dW bit
// for bit (the same GEMMs), upsampling and bilinear sampling bit for bit, GroupNorm to float
// rounding (its sums run in another order), the fused ReLUs bit for bit against the ops they
// fuse; results independent of the thread count; bad shapes named.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<double>;
using T = Tensor<double>;
using Vs = std::vector<V>;

namespace {

template <class S>
Tensor<S> randn(const Shape& shape, uint64_t seed, double scale = 1.0) {
  Rng rng(seed);
  return Tensor<double>::normal(shape, rng, 0.0, scale).cast<S>();
}

void expect_gradcheck(const std::string& name, const GradcheckFn& fn, const std::vector<T>& inputs) {
  const GradcheckResult r = gradcheck(name, fn, inputs);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.comparisons, 0) << name << ": nothing was compared";
}

template <class S>
Tensor<S> nhwc(const Tensor<S>& x) {
  return permute_tensor(x, {0, 2, 3, 1});
}

// The NCHW op and the channels-last op of the same inputs: y and every input gradient of
// sum(y * r), the channels-last ones permuted back. x is inputs[0] (NCHW), the rest as they are.
template <class S>
struct Pair {
  Tensor<S> y_nchw, y_nhwc;  // both NCHW
  std::vector<Tensor<S>> g_nchw, g_nhwc;
};

template <class S, class F, class G>
Pair<S> run_both(F nchw_op, G nhwc_op, const std::vector<Tensor<S>>& inputs, uint64_t seed) {
  Pair<S> out;
  for (int layout = 0; layout < 2; ++layout) {
    TapeScope scope;
    std::vector<Var<S>> v;
    for (size_t k = 0; k < inputs.size(); ++k) v.push_back(Var<S>::parameter(k == 0 && layout == 1 ? nhwc(inputs[0]) : inputs[k].clone()));
    Var<S> y = layout == 0 ? nchw_op(v) : nhwc_to_nchw(nhwc_op(v));
    const Var<S> r(randn<S>(y.shape(), seed));
    sum(y * r).backward();
    (layout == 0 ? out.y_nchw : out.y_nhwc) = y.value().clone();
    auto& g = layout == 0 ? out.g_nchw : out.g_nhwc;
    for (size_t k = 0; k < inputs.size(); ++k)
      g.push_back(k == 0 && layout == 1 ? permute_tensor(v[0].grad(), {0, 3, 1, 2}) : v[k].grad().clone());
  }
  return out;
}

template <class S>
bool same_bits(const Tensor<S>& a, const Tensor<S>& b) {
  return a.shape() == b.shape() && std::equal(a.data(), a.data() + a.numel(), b.data());
}

template <class S>
double max_abs_diff(const Tensor<S>& a, const Tensor<S>& b) {
  double m = 0;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::abs(double(a.data()[i]) - double(b.data()[i])));
  return m;
}

struct ConvCase {
  const char* name;
  Shape x, w;
  Conv2dOptions options;
};

std::vector<ConvCase> conv_cases() {
  Conv2dOptions asym;
  asym.stride = {2, 1};
  asym.padding = {1, 0};
  return {{"3x3 s1", {1, 8, 9, 11}, {16, 8, 3, 3}, Conv2dOptions().set_padding(1)},
          {"3x3 s2 odd", {1, 8, 9, 7}, {16, 8, 3, 3}, Conv2dOptions().set_stride(2).set_padding(1)},
          {"3x3 s2, 12 channels, 20 filters", {1, 12, 10, 13}, {20, 12, 3, 3}, Conv2dOptions().set_stride(2).set_padding(1)},
          {"1x1, batch 2", {2, 12, 6, 5}, {7, 12, 1, 1}, Conv2dOptions()},
          {"dilation 2", {1, 4, 8, 8}, {6, 4, 3, 3}, Conv2dOptions().set_dilation(2).set_padding(2)},
          {"3x3 s1 no padding", {1, 8, 9, 11}, {10, 8, 3, 3}, Conv2dOptions()},
          {"1x1 s2", {1, 12, 7, 9}, {5, 12, 1, 1}, Conv2dOptions().set_stride(2)},
          {"asymmetric stride and padding", {1, 5, 7, 6}, {9, 5, 3, 3}, asym}};
}

}  // namespace

TEST(ChannelsLast, Gradcheck) {
  for (const ConvCase& c : conv_cases()) {
    Shape x = c.x, w = c.w;
    x[1] = std::min<int64_t>(x[1], 3), w[1] = x[1], w[0] = std::min<int64_t>(w[0], 4);  // small enough for central differences
    x[2] = std::min<int64_t>(x[2], 7), x[3] = std::min<int64_t>(x[3], 6);
    const Conv2dOptions o = c.options;
    expect_gradcheck(std::string("conv2d_nhwc ") + c.name, [o](const Vs& v) { return conv2d_nhwc(v[0], v[1], v[2], o); },
                     {nhwc(randn<double>(x, 1)), randn<double>(w, 2, 0.5), randn<double>({w[0]}, 3)});
  }
  for (int64_t groups : {1, 2, 4})
    expect_gradcheck("group_norm_nhwc groups " + std::to_string(groups),
                     [groups](const Vs& v) { return group_norm_nhwc(v[0], groups, v[1], v[2], 1e-5); },
                     {randn<double>({2, 3, 2, 4}, 4), randn<double>({4}, 5), randn<double>({4}, 6)});
  expect_gradcheck("group_norm_nhwc no affine", [](const Vs& v) { return group_norm_nhwc(v[0], 3, V(), V(), 1e-5); },
                   {randn<double>({1, 4, 3, 6}, 7)});
  for (int64_t f : {1, 2, 3})
    expect_gradcheck("upsample_nearest_nhwc x" + std::to_string(f), [f](const Vs& v) { return upsample_nearest_nhwc(v[0], f); },
                     {randn<double>({2, 3, 2, 5}, 8)});
  expect_gradcheck("nchw_to_nhwc", [](const Vs& v) { return nchw_to_nhwc(v[0]); }, {randn<double>({2, 3, 4, 5}, 9)});
  expect_gradcheck("nhwc_to_nchw", [](const Vs& v) { return nhwc_to_nchw(v[0]); }, {randn<double>({2, 3, 4, 5}, 10)});
}

TEST(ChannelsLast, LayoutChangesArePermutes) {
  const Tensor<float> x = randn<float>({2, 19, 17, 21}, 11);  // sizes off the 16 x 16 tiles
  const Var<float> v(x);
  EXPECT_TRUE(same_bits(nchw_to_nhwc(v).value(), nhwc(x)));
  EXPECT_TRUE(same_bits(nhwc_to_nchw(nchw_to_nhwc(v)).value(), x));
}

TEST(ChannelsLast, ConvEqualsConv2dBitForBitInFloat) {
  PoisonGuard poison;  // an entry the kernels never write is NaN and fails
  for (const ConvCase& c : conv_cases()) {
    SCOPED_TRACE(c.name);
    const Conv2dOptions o = c.options;
    const Pair<float> p = run_both<float>([o](const std::vector<Var<float>>& v) { return conv2d(v[0], v[1], v[2], o); },
                                          [o](const std::vector<Var<float>>& v) { return conv2d_nhwc(v[0], v[1], v[2], o); },
                                          {randn<float>(c.x, 12), randn<float>(c.w, 13, 0.3), randn<float>({c.w[0]}, 14)}, 15);
    EXPECT_TRUE(same_bits(p.y_nhwc, p.y_nchw));
    EXPECT_TRUE(same_bits(p.g_nhwc[0], p.g_nchw[0])) << "dx";
    EXPECT_TRUE(same_bits(p.g_nhwc[1], p.g_nchw[1])) << "dw";
    EXPECT_LT(max_abs_diff(p.g_nhwc[2], p.g_nchw[2]), 1e-5 * (1 + max_abs_diff(p.g_nchw[2], Tensor<float>::zeros(p.g_nchw[2].shape()))))
        << "dbias (summed in another order)";
  }
}

TEST(ChannelsLast, ConvEqualsConv2dInDouble) {
  for (const ConvCase& c : conv_cases()) {
    SCOPED_TRACE(c.name);
    const Conv2dOptions o = c.options;
    const Pair<double> p = run_both<double>([o](const Vs& v) { return conv2d(v[0], v[1], v[2], o); },
                                            [o](const Vs& v) { return conv2d_nhwc(v[0], v[1], v[2], o); },
                                            {randn<double>(c.x, 16), randn<double>(c.w, 17, 0.3), randn<double>({c.w[0]}, 18)}, 19);
    EXPECT_LT(max_abs_diff(p.y_nhwc, p.y_nchw), 1e-12);
    for (size_t k = 0; k < 3; ++k) EXPECT_LT(max_abs_diff(p.g_nhwc[k], p.g_nchw[k]), 1e-11) << "input " << k;
  }
}

TEST(ChannelsLast, GroupNormEqualsGroupNorm) {
  // Shifted away from 0, as activations after a convolution can be: the one-pass variance holds.
  Tensor<float> xf = randn<float>({2, 16, 23, 29}, 20);
  for (int64_t i = 0; i < xf.numel(); ++i) xf.data()[i] += 3.0f;
  for (int64_t groups : {1, 4, 16}) {
    SCOPED_TRACE(groups);
    auto nchw_op = [groups](const auto& v) { return group_norm(v[0], groups, v[1], v[2], 1e-5); };
    auto nhwc_op = [groups](const auto& v) { return group_norm_nhwc(v[0], groups, v[1], v[2], 1e-5); };
    const Pair<float> f = run_both<float>(nchw_op, nhwc_op, {xf, randn<float>({16}, 21), randn<float>({16}, 22)}, 23);
    EXPECT_LT(max_abs_diff(f.y_nhwc, f.y_nchw), 1e-4);  // outputs up to ~5: a few ulps of statistics summed in another order
    for (size_t k = 0; k < 3; ++k) EXPECT_LT(max_abs_diff(f.g_nhwc[k], f.g_nchw[k]), 2e-3) << "input " << k;
    const Pair<double> d = run_both<double>(nchw_op, nhwc_op, {xf.cast<double>(), randn<double>({16}, 21), randn<double>({16}, 22)}, 23);
    EXPECT_LT(max_abs_diff(d.y_nhwc, d.y_nchw), 1e-12);
    for (size_t k = 0; k < 3; ++k) EXPECT_LT(max_abs_diff(d.g_nhwc[k], d.g_nchw[k]), 1e-10) << "input " << k;
  }
}

TEST(ChannelsLast, FusedReluGivesTheBitsOfTheTwoOps) {
  // group_norm_nhwc(..., relu) against group_norm_nhwc then relu; add_n_relu against a chain of
  // adds then relu: forward and every input gradient, bit for bit.
  const Tensor<float> x = randn<float>({1, 9, 11, 16}, 30), w = randn<float>({16}, 31), b = randn<float>({16}, 32);
  auto run = [&](bool fused) {
    TapeScope scope;
    Var<float> xv = Var<float>::parameter(x.clone()), wv = Var<float>::parameter(w.clone()), bv = Var<float>::parameter(b.clone());
    Var<float> y = fused ? group_norm_nhwc(xv, 4, wv, bv, 1e-5, true) : relu(group_norm_nhwc(xv, 4, wv, bv, 1e-5));
    Var<float> other = Var<float>::parameter(randn<float>(x.shape(), 33)), third = Var<float>::parameter(randn<float>(x.shape(), 34));
    Var<float> z = fused ? add_n_relu(std::vector<Var<float>>{y, other, third}) : relu((y + other) + third);
    sum(z * Var<float>(randn<float>(x.shape(), 35))).backward();
    return std::vector<Tensor<float>>{z.value().clone(), xv.grad().clone(),    wv.grad().clone(),
                                      bv.grad().clone(), other.grad().clone(), third.grad().clone()};
  };
  const auto fused = run(true), plain = run(false);
  for (size_t k = 0; k < fused.size(); ++k) EXPECT_TRUE(same_bits(fused[k], plain[k])) << k;
  expect_gradcheck("group_norm_nhwc relu", [](const Vs& v) { return group_norm_nhwc(v[0], 2, v[1], v[2], 1e-5, true); },
                   {randn<double>({1, 3, 3, 4}, 36), randn<double>({4}, 37), randn<double>({4}, 38)});
}

TEST(ChannelsLast, FusedReluWritesItsGradientOverItsSavedOutput) {
  // With no Var holding the fused op's output at backward time, dx takes the saved output's
  // buffer: the same bits as the unfused ops, with one full-size buffer fewer at the peak.
  const Tensor<float> x = randn<float>({1, 64, 64, 32}, 50), w = randn<float>({32}, 51), b = randn<float>({32}, 52);
  const Tensor<float> r = randn<float>(x.shape(), 53), other = randn<float>(x.shape(), 54);
  CachingAllocator& allocator = CachingAllocator::instance();
  auto run = [&](bool fused, double& peak_mb) {
    TapeScope scope;
    Var<float> xv = Var<float>::parameter(x.clone()), wv = Var<float>::parameter(w.clone()), bv = Var<float>::parameter(b.clone());
    const Var<float> o(other), rv(r);
    const int64_t before = allocator.stats().bytes_in_use;
    allocator.reset_peak();
    {
      const Var<float> loss = fused ? sum(add_n_relu(std::vector<Var<float>>{group_norm_nhwc(xv, 4, wv, bv, 1e-5, true), o}) * rv)
                                    : sum(relu(relu(group_norm_nhwc(xv, 4, wv, bv, 1e-5)) + o) * rv);
      loss.backward();
    }
    peak_mb = double(allocator.stats().peak_bytes_in_use - before) / 1e6;
    return std::vector<Tensor<float>>{xv.grad().clone(), wv.grad().clone(), bv.grad().clone()};
  };
  double peak_fused = 0, peak_plain = 0;
  const auto fused = run(true, peak_fused), plain = run(false, peak_plain);
  for (size_t k = 0; k < fused.size(); ++k) EXPECT_TRUE(same_bits(fused[k], plain[k])) << k;
  const double tensor_mb = double(x.numel()) * sizeof(float) / 1e6;
  EXPECT_LT(peak_fused, peak_plain - 0.9 * tensor_mb) << "fused " << peak_fused << " MB, unfused " << peak_plain << " MB";
  // A Var (or a view of it) still holding the output keeps it: backward then takes a buffer of its own.
  TapeScope scope;
  Var<float> xv = Var<float>::parameter(x.clone());
  const Var<float> y = group_norm_nhwc(xv, 4, Var<float>(), Var<float>(), 1e-5, true);
  const Var<float> s = add_n_relu(std::vector<Var<float>>{y, Var<float>(other)});
  const Tensor<float> y_before = y.value().clone(), view = s.value().reshape({-1}), s_before = s.value().clone();
  sum(s * Var<float>(r)).backward();
  EXPECT_TRUE(same_bits(y.value(), y_before));
  EXPECT_TRUE(same_bits(s.value(), s_before));
  EXPECT_TRUE(same_bits(view.reshape(s_before.shape()), s_before));
}

TEST(ChannelsLast, AddNIsTheChainOfAddsBitForBit) {
  const Tensor<float> a = randn<float>({2, 300, 70}, 60), b = randn<float>({2, 300, 70}, 61), c = randn<float>({2, 300, 70}, 62);
  auto run = [&](bool fused) {
    TapeScope scope;
    Var<float> av = Var<float>::parameter(a.clone()), bv = Var<float>::parameter(b.clone()), cv = Var<float>::parameter(c.clone());
    const Var<float> y = fused ? add_n(std::vector<Var<float>>{av, bv, cv, av}) : ((av + bv) + cv) + av;
    sum(y * Var<float>(randn<float>(a.shape(), 63))).backward();
    return std::vector<Tensor<float>>{y.value().clone(), av.grad().clone(), bv.grad().clone(), cv.grad().clone()};
  };
  const auto fused = run(true), plain = run(false);
  for (size_t k = 0; k < fused.size(); ++k) EXPECT_TRUE(same_bits(fused[k], plain[k])) << k;
}

TEST(ChannelsLast, BilinearSampleEqualsBilinearSampleBitForBit) {
  // Points inside, on the border and off the map; map and points both get gradients.
  const Tensor<float> map = randn<float>({5, 7, 9}, 40);  // [C, H, W]
  const Tensor<float> pts = Tensor<float>::from_data({4, 2}, {1.3f, 2.6f, 0.0f, 6.0f, 8.5f, -0.4f, 20.0f, 3.0f});
  auto run = [&](bool nhwc) {
    TapeScope scope;
    Var<float> m = Var<float>::parameter(nhwc ? permute_tensor(map, {1, 2, 0}) : map.clone()), p = Var<float>::parameter(pts.clone());
    Var<float> y = nhwc ? bilinear_sample_nhwc(m, p) : bilinear_sample(m, p);
    sum(y * Var<float>(randn<float>(y.shape(), 41))).backward();
    return std::vector<Tensor<float>>{y.value().clone(), nhwc ? permute_tensor(m.grad(), {2, 0, 1}) : m.grad().clone(), p.grad().clone()};
  };
  const auto a = run(false), b = run(true);
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(same_bits(a[k], b[k])) << k;
  expect_gradcheck("bilinear_sample_nhwc", [](const Vs& v) { return bilinear_sample_nhwc(v[0], v[1]); },
                   {randn<double>({4, 5, 3}, 42), Tensor<double>::from_data({2, 2}, {1.3, 2.6, 3.7, 0.2})});
}

TEST(ChannelsLast, UpsampleEqualsUpsampleBitForBit) {
  for (int64_t f : {2, 4}) {
    const Pair<float> p =
        run_both<float>([f](const auto& v) { return upsample_nearest(v[0], f); },
                        [f](const auto& v) { return upsample_nearest_nhwc(v[0], f); }, {randn<float>({2, 5, 7, 3}, 24)}, 25);
    EXPECT_TRUE(same_bits(p.y_nhwc, p.y_nchw));
    EXPECT_TRUE(same_bits(p.g_nhwc[0], p.g_nchw[0]));
  }
}

TEST(ChannelsLast, DoesNotDependOnTheThreadCount) {
  // Sizes above the ops' parallel thresholds (2^15 values): conv, GroupNorm with its ReLU,
  // upsampling and add_n_relu, forward and backward.
  const Tensor<float> x = randn<float>({1, 80, 72, 32}, 26), w = randn<float>({32, 32, 3, 3}, 27, 0.2);
  auto run = [&](int threads) {
    omp_set_num_threads(threads);
    TapeScope scope;
    Var<float> xv = Var<float>::parameter(x.clone()), wv = Var<float>::parameter(w.clone());
    const Conv2dOptions s2 = Conv2dOptions().set_stride(2).set_padding(1);
    Var<float> y = group_norm_nhwc(conv2d_nhwc(xv, wv, Var<float>(), s2), 8, Var<float>(), Var<float>(), 1e-5, true);  // [1, 40, 36, 32]
    Var<float> z = add_n_relu(std::vector<Var<float>>{upsample_nearest_nhwc(y, 2), xv});                               // [1, 80, 72, 32]
    sum(z * z).backward();
    return std::vector<Tensor<float>>{z.value().clone(), xv.grad().clone(), wv.grad().clone()};
  };
  const int saved = omp_get_max_threads();
  const auto one = run(1), two = run(2);
  omp_set_num_threads(saved);
  for (size_t k = 0; k < one.size(); ++k) EXPECT_TRUE(same_bits(one[k], two[k])) << k;
}

TEST(ChannelsLast, BadShapesAreNamed) {
  const Var<float> x(Tensor<float>::zeros({1, 6, 6, 4}));
  auto expect_error = [](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "expected an error naming " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error(
      [&] {
        conv2d_nhwc(x, Var<float>(Tensor<float>::zeros({4, 2, 3, 3})), Var<float>(), Conv2dOptions().set_groups(2));
      },
      "conv2d_nhwc: groups must be 1");
  expect_error([&] { conv2d_nhwc(x, Var<float>(Tensor<float>::zeros({4, 3, 3, 3})), Var<float>()); }, "expects 3 input channels");
  expect_error([&] { group_norm_nhwc(x, 3, Var<float>(), Var<float>()); }, "4 channels do not divide into 3 groups");
  expect_error([&] { upsample_nearest_nhwc(Var<float>(Tensor<float>::zeros({6, 4})), 2); }, "[N, H, W, C]");
}
