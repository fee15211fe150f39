// Our packed SGEMM against a double-precision reference, over edge shapes, transposes, alpha
// and beta, and the Eigen fallback.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "autograd/gemm_kernel.h"

using namespace pnp;

namespace {

void reference(bool ta, bool tb, int64_t m, int64_t n, int64_t k, double alpha, const float* a, int64_t lda, const float* b, int64_t ldb,
               double beta, std::vector<double>& c, int64_t ldc) {
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      double acc = 0;
      for (int64_t p = 0; p < k; ++p) {
        const double av = ta ? a[p * lda + i] : a[i * lda + p];
        const double bv = tb ? b[j * ldb + p] : b[p * ldb + j];
        acc += av * bv;
      }
      c[size_t(i * ldc + j)] = alpha * acc + beta * c[size_t(i * ldc + j)];
    }
}

void check_case(bool ta, bool tb, int64_t m, int64_t n, int64_t k, float alpha, float beta) {
  Rng rng(uint64_t(m * 131 + n * 17 + k));
  const int64_t lda = (ta ? m : k) + 3, ldb = (tb ? k : n) + 5, ldc = n + 2;
  const auto a = Tensor<float>::normal({(ta ? k : m) * lda}, rng);
  const auto b = Tensor<float>::normal({(tb ? n : k) * ldb}, rng);
  auto c = Tensor<float>::normal({m * ldc}, rng);
  std::vector<double> expected(c.data(), c.data() + c.numel());
  reference(ta, tb, m, n, k, alpha, a.data(), lda, b.data(), ldb, beta, expected, ldc);
  if (beta == 0.0f) c.fill(std::nanf(""));  // beta = 0 must not read C
  gemm<float>(ta, tb, m, n, k, alpha, a.data(), lda, b.data(), ldb, beta, c.data(), ldc);
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      const double want = expected[size_t(i * ldc + j)];
      ASSERT_NEAR(c[i * ldc + j], want, 1e-4 * std::sqrt(double(k)) * (1 + std::abs(want)))
          << "ta=" << ta << " tb=" << tb << " m=" << m << " n=" << n << " k=" << k << " at (" << i << ", " << j << ")";
    }
}

}  // namespace

TEST(Gemm, KernelAvailabilityFollowsTheCpu) {
  const char* env = std::getenv("PNP_GEMM");
  const bool forced_off = env && std::string(env) == "eigen";
  __builtin_cpu_init();
  EXPECT_EQ(sgemm_kernel_available(), !forced_off && __builtin_cpu_supports("avx512f"));
  std::printf("packed AVX-512 SGEMM kernel: %s\n", sgemm_kernel_available() ? "in use" : "not available (Eigen)");
}

TEST(Gemm, MatchesReferenceOnEdgeShapes) {
  for (int64_t m : {1, 7, 8, 9, 33})
    for (int64_t n : {1, 31, 32, 33, 70})
      for (int64_t k : {1, 5, 300})
        for (int t = 0; t < 4; ++t) check_case(t & 1, t & 2, m, n, k, 1.0f, 0.0f);
}

TEST(Gemm, AlphaBeta) {
  check_case(false, false, 17, 45, 19, 0.5f, 1.0f);
  check_case(true, false, 17, 45, 260, -2.0f, 0.25f);
  check_case(false, true, 130, 3100, 40, 1.0f, 1.0f);  // spans MC and NC blocks, threaded
}

TEST(Gemm, LargeThreaded) {
  check_case(false, false, 200, 300, 600, 1.0f, 0.0f);
  check_case(true, true, 300, 200, 513, 1.0f, 0.0f);
  // M split over threads in several MC blocks, N a partial last panel, K several blocks: B's full
  // panels packed by the first micro-kernel of each block, the partial one by the packer.
  check_case(false, false, 1000, 70, 600, 1.0f, 0.0f);
  check_case(false, false, 130, 3200, 300, 0.5f, 1.0f);
}

TEST(Gemm, DoubleGoesThroughEigen) {
  const int64_t m = 5, n = 6, k = 7;
  Rng rng(3);
  auto a = Tensor<double>::normal({m, k}, rng), b = Tensor<double>::normal({k, n}, rng);
  auto c = Tensor<double>::empty({m, n});
  gemm<double>(false, false, m, n, k, 1.0, a.data(), k, b.data(), n, 0.0, c.data(), n);
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      double acc = 0;
      for (int64_t p = 0; p < k; ++p) acc += a[i * k + p] * b[p * n + j];
      EXPECT_NEAR(c[i * n + j], acc, 1e-12);
    }
}
