// The op profiler (autograd/profiler.h): rows by op kind and phase, call counts, FLOPs from the
// ops that know them, self time net of nested scopes, nothing recorded while off.
#include <gtest/gtest.h>

#include "autograd/autograd.h"

using namespace pnp;

namespace {

const ProfileRow* find_row(const std::vector<ProfileRow>& rows, const std::string& name, ProfilePhase phase) {
  for (const ProfileRow& r : rows)
    if (r.name == name && r.phase == phase) return &r;
  return nullptr;
}

// Leaves the profiler off whatever a test does.
struct ProfilerOff {
  ~ProfilerOff() { Profiler::set_enabled(false); }
};

}  // namespace

TEST(Profiler, CountsEachOpKindForwardAndBackwardWithItsFlops) {
  ProfilerOff off;
  Rng rng(1);
  const Var<float> x = Var<float>::parameter(Tensor<float>::normal({1, 8, 12, 12}, rng));  // [1, C, H, W]
  const Var<float> w = Var<float>::parameter(Tensor<float>::normal({16, 8, 3, 3}, rng));   // [F, C, 3, 3]
  Profiler::set_enabled(true);
  Var<float> y = conv2d(x, w, Var<float>(), Conv2dOptions().set_padding(1));  // [1, 16, 12, 12]
  y = relu(y);
  y = relu(y);
  sum(y).backward();
  Profiler::set_enabled(false);
  const std::vector<ProfileRow> rows = Profiler::rows();
  const double conv_flops = 2.0 * 16 * (8 * 9) * (12 * 12);
  const ProfileRow* conv_f = find_row(rows, "conv2d", ProfilePhase::kForward);
  const ProfileRow* conv_b = find_row(rows, "conv2d", ProfilePhase::kBackward);
  const ProfileRow* relu_f = find_row(rows, "relu", ProfilePhase::kForward);
  const ProfileRow* relu_b = find_row(rows, "relu", ProfilePhase::kBackward);
  ASSERT_TRUE(conv_f && conv_b && relu_f && relu_b);
  EXPECT_EQ(conv_f->calls, 1);
  EXPECT_EQ(relu_f->calls, 2);
  EXPECT_EQ(relu_b->calls, 2);
  EXPECT_NEAR(conv_f->flops, conv_flops, 1e-6 * conv_flops);
  EXPECT_NEAR(conv_b->flops, 2 * conv_flops, 1e-6 * conv_flops);  // dX and dW
  EXPECT_EQ(relu_f->flops, 0);
  EXPECT_GT(conv_f->self_s, 0);
  EXPECT_LE(conv_f->self_s, conv_f->total_s);
}

TEST(Profiler, SelfTimeExcludesNestedScopes) {
  ProfilerOff off;
  Rng rng(2);
  const Var<float> a = Var<float>::parameter(Tensor<float>::normal({256, 256}, rng));  // [256, 256]
  Profiler::set_enabled(true);
  {
    PNP_PROFILE_REGION("outer region");
    for (int i = 0; i < 3; ++i) {
      NoGradGuard no_grad;
      (void)matmul(a, a);
    }
  }
  Profiler::set_enabled(false);
  const std::vector<ProfileRow> rows = Profiler::rows();
  const ProfileRow* region = find_row(rows, "outer region", ProfilePhase::kRegion);
  const ProfileRow* mm = find_row(rows, "matmul", ProfilePhase::kForward);
  ASSERT_TRUE(region && mm);
  EXPECT_EQ(mm->calls, 3);
  EXPECT_NEAR(mm->flops, 3 * 2.0 * 256 * 256 * 256, 1.0);  // reported by gemm to the op that called it
  EXPECT_EQ(region->flops, 0);                             // the matmuls' FLOPs are theirs, not the region's
  EXPECT_NEAR(region->self_s + mm->total_s, region->total_s, 1e-9);
  EXPECT_LT(region->self_s, region->total_s);
}

TEST(Profiler, RecordsNothingWhileOffAndRestartsEmpty) {
  ProfilerOff off;
  Rng rng(3);
  const Var<float> x = Var<float>::parameter(Tensor<float>::normal({4, 4}, rng));  // [4, 4]
  Profiler::set_enabled(true);
  (void)relu(x);
  Profiler::set_enabled(false);
  (void)exp(x);
  std::vector<ProfileRow> rows = Profiler::rows();
  EXPECT_TRUE(find_row(rows, "relu", ProfilePhase::kForward));
  EXPECT_FALSE(find_row(rows, "exp", ProfilePhase::kForward));
  Profiler::set_enabled(true);  // a fresh start
  (void)exp(x);
  rows = Profiler::rows();
  EXPECT_FALSE(find_row(rows, "relu", ProfilePhase::kForward));
  EXPECT_TRUE(find_row(rows, "exp", ProfilePhase::kForward));
  const std::string table = Profiler::table();
  EXPECT_NE(table.find("exp"), std::string::npos);
  EXPECT_NE(table.find("Self CPU"), std::string::npos);
  EXPECT_NE(table.find("wall"), std::string::npos);
}
