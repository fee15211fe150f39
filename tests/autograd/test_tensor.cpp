// Tensor, shapes, the RNG and the caching allocator.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"

using namespace pnp;

TEST(Tensor, CreationAndIndexing) {
  auto z = Tensor<float>::zeros({2, 3});
  EXPECT_EQ(z.numel(), 6);
  EXPECT_EQ(z.dim(), 2);
  EXPECT_EQ(z.size(-1), 3);
  for (int64_t i = 0; i < 6; ++i) EXPECT_EQ(z[i], 0.0f);
  auto o = Tensor<double>::ones({4});
  EXPECT_DOUBLE_EQ(o.array().sum(), 4.0);
  auto f = Tensor<double>::full({2, 2}, 2.5);
  EXPECT_DOUBLE_EQ(f.at({1, 1}), 2.5);
  auto a = Tensor<int64_t>::arange(5);
  EXPECT_EQ(a[4], 4);
  auto r = Tensor<double>::arange(0.0, 1.0, 0.25);
  ASSERT_EQ(r.numel(), 4);
  EXPECT_DOUBLE_EQ(r[3], 0.75);
  auto d = Tensor<float>::from_data({2, 2}, {1, 2, 3, 4});
  EXPECT_EQ(d.at({1, 0}), 3.0f);
  EXPECT_EQ(Tensor<float>::scalar(3.0f).item(), 3.0f);
  EXPECT_EQ(Tensor<float>::scalar(3.0f).dim(), 0);
}

TEST(Tensor, ReshapeSharesStorageCloneDoesNot) {
  auto t = Tensor<float>::arange(0.0, 12.0, 1.0);
  auto v = t.reshape({3, -1});
  EXPECT_EQ(v.shape(), (Shape{3, 4}));
  EXPECT_TRUE(v.shares_storage_with(t));
  v.at({2, 3}) = 100.0f;
  EXPECT_EQ(t[11], 100.0f);
  auto c = t.clone();
  EXPECT_FALSE(c.shares_storage_with(t));
  c[0] = -1.0f;
  EXPECT_EQ(t[0], 0.0f);
}

TEST(Tensor, ErrorsNameTheProblem) {
  auto t = Tensor<float>::zeros({2, 3});
  try {
    t.reshape({4, 2});
    FAIL() << "reshape should throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("[2, 3]"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[4, 2]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(t.at({2, 0}), Error);
  EXPECT_THROW(Tensor<float>::from_data({3}, {1.0f, 2.0f}), Error);
  try {
    check_same_shape({2, 3}, {3, 2}, "my_op");
    FAIL();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("my_op"), std::string::npos);
    EXPECT_NE(msg.find("[2, 3]"), std::string::npos);
    EXPECT_NE(msg.find("[3, 2]"), std::string::npos);
  }
}

TEST(Shape, Broadcasting) {
  EXPECT_EQ(broadcast_shapes({2, 1, 4}, {3, 1}, "t"), (Shape{2, 3, 4}));
  EXPECT_EQ(broadcast_shapes({}, {5}, "t"), (Shape{5}));
  EXPECT_THROW(broadcast_shapes({2, 3}, {4}, "t"), Error);
  EXPECT_EQ(broadcast_strides({3, 1}, {2, 3, 4}), (std::vector<int64_t>{0, 1, 0}));
}

TEST(Rng, DeterministicAndReasonable) {
  Rng a(42), b(42), c(43);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(a.next_u64(), b.next_u64());
  EXPECT_NE(Rng(42).next_u64(), c.next_u64());
  Rng r(1);
  double sum = 0, sq = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = r.normal();
    sum += x;
    sq += x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.01);
  EXPECT_NEAR(sq / n, 1.0, 0.01);
  for (int i = 0; i < 1000; ++i) {
    const double u = r.uniform();
    EXPECT_GE(u, 0.0);
    EXPECT_LT(u, 1.0);
    const int64_t k = r.randint(-3, 4);
    EXPECT_GE(k, -3);
    EXPECT_LT(k, 4);
  }
  auto state = r.state();
  const double next = r.uniform();
  r.set_state(state);
  EXPECT_EQ(r.uniform(), next);
  Rng s1(9), s2(9);
  auto t1 = Tensor<float>::normal({64}, s1), t2 = Tensor<float>::normal({64}, s2);
  for (int64_t i = 0; i < 64; ++i) EXPECT_EQ(t1[i], t2[i]);
}

TEST(Allocator, ReusesFreedBlocks) {
  auto& alloc = CachingAllocator::instance();
  { auto warm = Tensor<float>::empty({1 << 20}); }
  const AllocatorStats before = alloc.stats();
  for (int i = 0; i < 10; ++i) {
    auto t = Tensor<float>::empty({1 << 20});
    t[0] = 1.0f;
  }
  const AllocatorStats after = alloc.stats();
  EXPECT_EQ(after.allocations - before.allocations, 10);
  EXPECT_EQ(after.cache_hits - before.cache_hits, 10);
  EXPECT_EQ(after.bytes_in_use, before.bytes_in_use);
}

TEST(Allocator, RoundSizeBuckets) {
  EXPECT_EQ(CachingAllocator::round_size(1), 64u);
  EXPECT_EQ(CachingAllocator::round_size(4096), 4096u);
  EXPECT_EQ(CachingAllocator::round_size(4097), 5120u);
  for (size_t s : {size_t(5000), size_t(100000), size_t(3) << 20, size_t(123456789)}) {
    const size_t r = CachingAllocator::round_size(s);
    EXPECT_GE(r, s);
    EXPECT_LE(double(r), 1.25 * double(s) + 64);
  }
}

TEST(Allocator, PoisonFillsWithNaN) {
  PoisonGuard poison;
  auto t = Tensor<double>::empty({16});
  for (int64_t i = 0; i < 16; ++i) EXPECT_TRUE(std::isnan(t[i]));
  auto z = Tensor<double>::zeros({16});
  for (int64_t i = 0; i < 16; ++i) EXPECT_EQ(z[i], 0.0);
}

TEST(Allocator, AlignedTo64Bytes) {
  for (int64_t n : {1, 7, 100, 5000}) {
    auto t = Tensor<float>::empty({n});
    EXPECT_EQ(reinterpret_cast<uintptr_t>(t.data()) % 64, 0u);
  }
}
