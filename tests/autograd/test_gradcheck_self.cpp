// gradcheck itself must fail when a backward is wrong, leaves an entry unwritten, or
// overwrites instead of accumulating; and it must name the op, input, index and both values.
#include <gtest/gtest.h>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<double>;
using T = Tensor<double>;
using Vs = std::vector<V>;

namespace {
T inputs() { return T::from_data({4}, {0.5, -1.0, 2.0, 0.25}); }
}  // namespace

TEST(GradcheckSelf, PassesOnACorrectOp) {
  auto r = gradcheck("square", [](const Vs& v) { return v[0] * v[0]; }, {inputs()});
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(GradcheckSelf, CatchesAWrongBackwardAndNamesIt) {
  auto wrong = [](const Vs& v) {
    const T x = v[0].value();
    T y = T::empty(x.shape());
    for (int64_t i = 0; i < x.numel(); ++i) y[i] = x[i] * x[i];
    return record_op<double>("wrong_square", std::move(y), {&v[0]}, [x](const T& g, GradSink<double>& sink) {
      T d = T::empty(x.shape());
      for (int64_t i = 0; i < x.numel(); ++i) d[i] = g[i] * 3.0 * x[i];  // should be 2x
      sink.add(0, std::move(d));
    });
  };
  auto r = gradcheck("wrong_square", wrong, {inputs()}, GradcheckOptions{.input_names = {"x"}});
  ASSERT_FALSE(r.ok);
  EXPECT_NE(r.message.find("wrong_square"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("input 0 (x)"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("element [0]"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("analytic 1.5"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("numerical 1"), std::string::npos) << r.message;
}

TEST(GradcheckSelf, CatchesAnUnwrittenEntry) {
  auto leaky = [](const Vs& v) {
    const T x = v[0].value();
    return record_op<double>("skips_last", x.clone(), {&v[0]}, [](const T& g, GradSink<double>& sink) {
      T d = T::empty(g.shape());  // poisoned with NaN under gradcheck
      for (int64_t i = 0; i + 1 < g.numel(); ++i) d[i] = g[i];
      sink.add(0, std::move(d));
    });
  };
  auto r = gradcheck("skips_last", leaky, {inputs()});
  ASSERT_FALSE(r.ok);
  EXPECT_NE(r.message.find("NaN"), std::string::npos) << r.message;
}

TEST(GradcheckSelf, CatchesAnOverwritingBackward) {
  // Writes straight into the input's gradient, dropping what was there before.
  auto overwrites = [](const Vs& v) {
    const T x = v[0].value();
    auto slot = v[0].slot();
    return record_op<double>("overwrites", x.clone(), {&v[0]}, [slot](const T& g, GradSink<double>&) {
      if (slot) slot->grad = g.clone();
    });
  };
  auto r = gradcheck("overwrites", overwrites, {inputs()});
  ASSERT_FALSE(r.ok);
  EXPECT_NE(r.message.find("accumulation"), std::string::npos) << r.message;
}

TEST(GradcheckSelf, RandomProjectionsCatchAWrongBackward) {
  auto wrong = [](const Vs& v) {
    const T x = v[0].value();
    return record_op<double>("wrong_scale", x.clone(), {&v[0]}, [](const T& g, GradSink<double>& sink) {
      T d = g.clone();
      d[d.numel() / 2] *= 1.1;
      sink.add(0, std::move(d));
    });
  };
  Rng rng(1);
  auto r = gradcheck("wrong_scale", wrong, {T::normal({300}, rng)}, GradcheckOptions{.max_full = 100});
  ASSERT_FALSE(r.ok);
  EXPECT_NE(r.message.find("random projection"), std::string::npos) << r.message;
}
