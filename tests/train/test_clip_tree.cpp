// The fixed-order clip gradient tree (Note [Fixed-order gradient sum]): every rank's frontier
// covers its share with nodes of the one tree; the sum assembled from K ranks' frontiers, as
// ClipGradients::reduce assembles it, equals the one-process sum bit for bit for every K dividing
// B (on data where the order of additions shows); ClipGradients in one process sums the clips'
// gradients in that tree and leaves a parameter no clip reached without a gradient.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <map>
#include <set>

#include "autograd/error.h"
#include "autograd/rng.h"
#include "train/clip_tree.h"
#include "train/distributed.h"

using namespace pnp;

namespace {

void tree_nodes(ClipRange node, std::set<std::pair<int64_t, int64_t>>& out) {
  out.insert({node.lo, node.hi});
  if (node.hi - node.lo == 1) return;
  const int64_t mid = node.lo + (node.hi - node.lo) / 2;
  tree_nodes({node.lo, mid}, out), tree_nodes({mid, node.hi}, out);
}

// Leaves of mixed magnitudes, so that another order of additions gives other bits.
std::vector<std::vector<float>> random_leaves(int64_t clips, int64_t count, uint64_t seed) {
  Rng rng(seed);
  std::vector<std::vector<float>> leaves(static_cast<size_t>(clips), std::vector<float>(static_cast<size_t>(count)));
  for (auto& leaf : leaves)
    for (float& x : leaf) x = float((rng.uniform() - 0.5) * std::pow(10.0, 8 * rng.uniform() - 4));
  return leaves;
}

// The sum as K ranks assemble it: each its share's frontier nodes from its leaves, then the tree's
// top from every rank's frontier nodes.
std::vector<float> assembled_sum(const std::vector<std::vector<float>>& leaves, int64_t k) {
  const int64_t clips = int64_t(leaves.size()), count = int64_t(leaves[0].size()), per_rank = clips / k;
  std::map<std::pair<int64_t, int64_t>, std::vector<float>> frontier_sums;
  for (int64_t rank = 0; rank < k; ++rank) {
    const ClipRange share{rank * per_rank, (rank + 1) * per_rank};
    const auto leaf = [&](ClipRange r) -> const float* {
      return r.hi - r.lo == 1 && r.lo >= share.lo && r.lo < share.hi ? leaves[size_t(r.lo)].data() : nullptr;
    };
    for (const ClipRange& node : tree_frontier(clips, share)) {
      std::vector<float>& sum = frontier_sums[{node.lo, node.hi}];
      sum.resize(size_t(count));
      tree_sum(node, leaf, count, sum.data());
    }
  }
  std::vector<float> out(static_cast<size_t>(count));
  tree_sum(
      {0, clips},
      [&](ClipRange r) -> const float* {
        auto it = frontier_sums.find({r.lo, r.hi});
        return it == frontier_sums.end() ? nullptr : it->second.data();
      },
      count, out.data());
  return out;
}

}  // namespace

TEST(ClipTree, EachSharesFrontierIsTreeNodesCoveringItInOrder) {
  for (int64_t clips = 1; clips <= 16; ++clips) {
    std::set<std::pair<int64_t, int64_t>> nodes;
    tree_nodes({0, clips}, nodes);
    for (int64_t k = 1; k <= clips; ++k) {
      if (clips % k) continue;
      for (int64_t rank = 0; rank < k; ++rank) {
        const ClipRange share{rank * clips / k, (rank + 1) * clips / k};
        int64_t next = share.lo;
        for (const ClipRange& node : tree_frontier(clips, share)) {
          EXPECT_TRUE(nodes.count({node.lo, node.hi})) << clips << " clips, [" << node.lo << ", " << node.hi << ")";
          EXPECT_EQ(node.lo, next);
          next = node.hi;
        }
        EXPECT_EQ(next, share.hi) << clips << " clips, rank " << rank << " of " << k;
      }
    }
  }
  EXPECT_EQ(tree_frontier(4, {0, 2}), (std::vector<ClipRange>{{0, 2}}));
  EXPECT_EQ(tree_frontier(6, {0, 2}), (std::vector<ClipRange>{{0, 1}, {1, 2}}));  // [0, 3) splits into [0, 1) and [1, 3)
}

TEST(ClipTree, TheSumFromKRanksIsTheOneProcessSumBitForBit) {
  const int64_t count = 4096;
  for (int64_t clips : {2, 3, 4, 6, 8, 12}) {
    const auto leaves = random_leaves(clips, count, uint64_t(clips));
    const std::vector<float> one = assembled_sum(leaves, 1);
    std::vector<float> in_clip_order(size_t(count), 0.0f);  // the order a plain loop over the clips would use
    for (const auto& leaf : leaves)
      for (int64_t i = 0; i < count; ++i) in_clip_order[size_t(i)] += leaf[size_t(i)];
    if (clips >= 3) {
      EXPECT_NE(one, in_clip_order) << "the data should show the order of additions";
    }
    for (int64_t k = 2; k <= clips; ++k) {
      if (clips % k) continue;
      const std::vector<float> many = assembled_sum(leaves, k);
      for (int64_t i = 0; i < count; ++i)
        ASSERT_EQ(std::bit_cast<uint32_t>(many[size_t(i)]), std::bit_cast<uint32_t>(one[size_t(i)]))
            << clips << " clips on " << k << " ranks, element " << i;
    }
  }
}

TEST(ClipTree, ClipGradientsInOneProcessSumTheClipsInTheTree) {
  Var<float> reached = Var<float>::parameter(Tensor<float>::zeros({5}));
  Var<float> never = Var<float>::parameter(Tensor<float>::zeros({2}));
  const auto leaves = random_leaves(3, 5, 9);
  ClipGradients gradients({&reached, &never}, 3, Distributed::world(), 4);
  EXPECT_EQ(gradients.share(), (ClipRange{0, 3}));
  EXPECT_EQ(gradients.bytes_sent_per_step(), 0);
  for (int64_t clip = 0; clip < 3; ++clip) {
    reached.set_grad(Tensor<float>::from_data({5}, leaves[size_t(clip)]));
    gradients.take(clip);
    EXPECT_FALSE(reached.has_grad()) << "the next clip's backward starts from zero";
  }
  gradients.reduce(1, 1.0);
  ASSERT_TRUE(reached.has_grad());
  EXPECT_FALSE(never.has_grad()) << "a parameter no clip reached keeps no gradient (Adam leaves it alone)";
  const std::vector<float> want = assembled_sum(leaves, 1);  // (leaf 0 + (leaf 1 + leaf 2))
  for (int64_t i = 0; i < 5; ++i) {
    EXPECT_EQ(reached.grad().data()[i], want[size_t(i)]);
    EXPECT_EQ(want[size_t(i)], leaves[0][size_t(i)] + (leaves[1][size_t(i)] + leaves[2][size_t(i)]));
  }
  EXPECT_THROW(ClipGradients({&reached}, 3, Distributed::world(), 4).take(3), Error);
  EXPECT_THROW(gradients.reduce(2, 1.0), Error) << "a step whose clips were not all taken";
}
