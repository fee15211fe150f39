// The tape and Var: recording, reverse replay, accumulation, grad mode, detach, lifetime errors.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <thread>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<double>;

static Tensor<double> vec(std::initializer_list<double> v) { return Tensor<double>::from_data({int64_t(v.size())}, v); }

static void expect_error_contains(const std::function<void()>& f, const std::string& needle) {
  try {
    f();
    FAIL() << "expected an error containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Tape, BackwardFromScalar) {
  V x = V::parameter(vec({1, 2, 3}));
  V y = sum(x * x);  // dy/dx = 2x
  y.backward();
  EXPECT_DOUBLE_EQ(x.grad()[0], 2);
  EXPECT_DOUBLE_EQ(x.grad()[2], 6);
}

TEST(Tape, BackwardFromGivenGradient) {
  V x = V::parameter(vec({1, 2}));
  V y = x * 3.0;
  y.backward(vec({1, 10}));
  EXPECT_DOUBLE_EQ(x.grad()[0], 3);
  EXPECT_DOUBLE_EQ(x.grad()[1], 30);
  V z = V::parameter(vec({1, 2}));
  expect_error_contains([&] { (z * 2.0).backward(); }, "only a scalar");
}

TEST(Tape, GradientsAccumulateAcrossBackwardCalls) {
  V x = V::parameter(vec({1, 2}));
  sum(x * 2.0).backward();
  sum(x * 3.0).backward();
  EXPECT_DOUBLE_EQ(x.grad()[0], 5);
  x.zero_grad();
  EXPECT_FALSE(x.has_grad());
  sum(x).backward();
  EXPECT_DOUBLE_EQ(x.grad()[1], 1);
}

TEST(Tape, SharedInputAccumulatesWithinOneBackward) {
  V x = V::parameter(vec({2}));
  V y = x * x + x;  // 2x + 1
  y.backward(vec({1}));
  EXPECT_DOUBLE_EQ(x.grad()[0], 5);
}

TEST(Tape, NoGradGuardRecordsNothing) {
  V x = V::parameter(vec({1, 2}));
  const int64_t before = Tape::current()->size();
  {
    NoGradGuard guard;
    V y = x * 2.0;
    EXPECT_FALSE(y.requires_grad());
    EXPECT_FALSE(GradMode::enabled());
  }
  EXPECT_TRUE(GradMode::enabled());
  EXPECT_EQ(Tape::current()->size(), before);
}

TEST(Tape, ConstantsRecordNothing) {
  V a(vec({1, 2})), b(vec({3, 4}));
  const int64_t before = Tape::current()->size();
  V c = a * b + a;
  EXPECT_FALSE(c.requires_grad());
  EXPECT_EQ(Tape::current()->size(), before);
}

TEST(Tape, DetachStopsGradient) {
  V x = V::parameter(vec({3}));
  V y = x * x;
  V z = y.detach() * x;  // treats y as a constant 9: dz/dx = 9
  z.backward(vec({1}));
  EXPECT_DOUBLE_EQ(x.grad()[0], 9);
  EXPECT_TRUE(y.detach().value().shares_storage_with(y.value()));
}

TEST(Tape, LeavesLiveOutsideTheTape) {
  TapeScope scope;
  V x = V::parameter(vec({1}));
  EXPECT_TRUE(x.is_leaf());
  EXPECT_EQ(scope.tape()->size(), 0);
  V y = x * 2.0;
  EXPECT_EQ(scope.tape()->size(), 1);
  EXPECT_FALSE(y.is_leaf());
  EXPECT_STREQ(y.op_name(), "mul_scalar");
}

TEST(Tape, IntermediateGradientsFreedUnlessRetained) {
  V x = V::parameter(vec({1, 2}));
  V h = x * 2.0, k = x * 3.0;
  k.retain_grad();
  V y = sum(h * k);
  y.backward();
  EXPECT_FALSE(h.has_grad());
  EXPECT_TRUE(k.has_grad());
  EXPECT_DOUBLE_EQ(k.grad()[1], 4);  // d/dk sum(h k) = h
  expect_error_contains([&] { h.grad(); }, "retain_grad");
}

TEST(Tape, ReleasesSavedTensorsAfterBackward) {
  auto& alloc = CachingAllocator::instance();
  V x = V::parameter(Tensor<double>::ones({1 << 16}));
  const int64_t in_use_before = alloc.stats().bytes_in_use;
  int64_t during = 0;
  {
    V y = sum(exp(x) * x);  // exp saves its output: 512 KiB
    during = alloc.stats().bytes_in_use;
    y.backward();
  }
  EXPECT_GT(during, in_use_before + (1 << 19));
  // What remains is x's gradient only.
  EXPECT_LE(alloc.stats().bytes_in_use, in_use_before + (1 << 19) + 4096);
  EXPECT_TRUE(x.has_grad());
}

TEST(Tape, SpansThousandsOfOpsAcrossCalls) {
  // A recurrent chain over many "frames", each call adding ops to the same tape.
  V w = V::parameter(vec({0.999}));
  V h(vec({1.0}));
  auto frame = [&](const V& state) { return tanh(state * w + 0.01); };
  for (int t = 0; t < 3000; ++t) h = frame(h);
  EXPECT_GE(Tape::current()->size(), 9000);
  sum(h).backward();  // reverse loop: no recursion, no stack overflow
  EXPECT_TRUE(w.has_grad());
  EXPECT_TRUE(std::isfinite(w.grad()[0]));
  EXPECT_EQ(Tape::current()->size(), 0);  // a fresh tape is current
}

TEST(Tape, UseAfterBackwardIsAClearError) {
  V x = V::parameter(vec({1, 2}));
  V y = x * 2.0;
  sum(y).backward();
  expect_error_contains([&] { V z = y * 3.0; }, "already run backward");
  V z = y.detach() * 3.0;  // detached: fine
  EXPECT_FALSE(z.requires_grad());
  EXPECT_DOUBLE_EQ(y.value()[1], 4);  // values stay readable
}

TEST(Tape, BackwardTwiceIsAClearError) {
  V x = V::parameter(vec({1, 2}));
  V y = sum(x * 2.0);
  y.backward();
  expect_error_contains([&] { y.backward(); }, "already run backward");
}

TEST(Tape, BackwardThroughFreedTapeIsAClearError) {
  V x = V::parameter(vec({1, 2}));
  V y;
  {
    TapeScope scope;
    y = sum(x * 2.0);
  }
  expect_error_contains([&] { y.backward(); }, "no longer exists");
  expect_error_contains([&] { V z = y * 2.0; }, "no longer exists");
}

TEST(Tape, BackwardWithoutGradIsAClearError) {
  V x(vec({1, 2}));
  expect_error_contains([&] { sum(x).backward(); }, "does not require a gradient");
}

TEST(Tape, ScopeNeverRestoresAConsumedTape) {
  V x = V::parameter(vec({1, 2}));
  V y = sum(x * 2.0);  // on the thread's tape
  {
    TapeScope scope;
    y.backward();  // consumes the outer tape while the scope's tape is current
  }
  V z = x * 3.0;  // records onto a fresh current tape, not the consumed one
  EXPECT_TRUE(z.requires_grad());
  sum(z).backward();
  EXPECT_DOUBLE_EQ(x.grad()[0], 5);
}

TEST(Tape, SetGradStoresACopy) {
  V a = V::parameter(vec({1, 2})), b = V::parameter(vec({1, 2}));
  const Tensor<double> shared = vec({10, 10});
  a.set_grad(shared);
  b.set_grad(shared);
  sum(a * 2.0).backward();
  EXPECT_DOUBLE_EQ(a.grad()[0], 12);
  EXPECT_DOUBLE_EQ(b.grad()[0], 10);
  EXPECT_DOUBLE_EQ(shared[0], 10);
}

TEST(Tape, TwoTapesCannotMix) {
  V x = V::parameter(vec({1}));
  V y = x * 2.0;  // on the thread's current tape
  TapeScope scope;
  expect_error_contains([&] { V z = y * 3.0; }, "one backward cannot span two tapes");
}

TEST(Tape, GradModeIsThreadLocal) {
  NoGradGuard guard;
  bool other_thread_enabled = false;
  std::thread t([&] { other_thread_enabled = GradMode::enabled(); });
  t.join();
  EXPECT_TRUE(other_thread_enabled);
  EXPECT_FALSE(GradMode::enabled());
}

TEST(Tape, BroadcastGradientIsReducedToInputShape) {
  V a = V::parameter(Tensor<double>::ones({2, 3}));
  V b = V::parameter(vec({1, 2, 3}));
  V c = V::parameter(Tensor<double>::ones({2, 1}));
  sum(a * b + c).backward();
  EXPECT_EQ(b.grad().shape(), (Shape{3}));
  EXPECT_DOUBLE_EQ(b.grad()[0], 2);
  EXPECT_EQ(c.grad().shape(), (Shape{2, 1}));
  EXPECT_DOUBLE_EQ(c.grad()[0], 3);
}

TEST(Tape, WrongGradientShapeNamesOpAndInput) {
  V x = V::parameter(vec({1, 2, 3}));
  V y = record_op<double>("broken_op", x.value().clone(), {&x},
                          [](const Tensor<double>&, GradSink<double>& sink) { sink.add(0, Tensor<double>::ones({4})); });
  expect_error_contains([&] { sum(y).backward(); }, "broken_op");
}

// Memory on the tape: relu's backward reads its output (y > 0 exactly where x > 0), so the input
// of a relu, when nothing else keeps it, is freed at once instead of living until backward.
TEST(Tape, ReluKeepsOnlyItsOutputForBackward) {
  Rng rng(5);
  const int64_t n = 1 << 20;
  const Var<float> x = Var<float>::parameter(Tensor<float>::normal({n}, rng));  // [n]
  CachingAllocator& allocator = CachingAllocator::instance();
  const int64_t before = allocator.stats().bytes_in_use;
  Var<float> y;
  {
    const Var<float> z = mul_scalar(x, 2.0);  // [n], an intermediate nothing but relu reads
    y = relu(z);                              // [n]
  }
  const int64_t kept = allocator.stats().bytes_in_use - before;
  EXPECT_LT(kept, int64_t(1.5 * double(n) * sizeof(float))) << "more than relu's output is alive";
  sum(y).backward();
  const Tensor<float> g = x.grad();
  for (int64_t i = 0; i < n; i += 997) EXPECT_EQ(g[i], x.value()[i] > 0 ? 2.0f : 0.0f);
}
