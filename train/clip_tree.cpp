// The fixed-order clip gradient tree; see clip_tree.h (Note [Fixed-order gradient sum]).
#include "train/clip_tree.h"

#include <algorithm>

#include "autograd/error.h"

namespace pnp {

namespace {

void collect_frontier(ClipRange node, ClipRange share, std::vector<ClipRange>& out) {
  if (node.hi <= share.lo || node.lo >= share.hi) return;  // outside the share
  if (node.lo >= share.lo && node.hi <= share.hi) {
    out.push_back(node);
    return;
  }
  const int64_t mid = node.lo + (node.hi - node.lo) / 2;
  collect_frontier({node.lo, mid}, share, out);
  collect_frontier({mid, node.hi}, share, out);
}

}  // namespace

std::vector<ClipRange> tree_frontier(int64_t clips, ClipRange share) {
  PNP_CHECK(clips >= 1 && share.lo >= 0 && share.lo < share.hi && share.hi <= clips, "tree_frontier: the share [", share.lo, ", ", share.hi,
            ") is not inside the ", clips, " clips");
  std::vector<ClipRange> out;
  collect_frontier({0, clips}, share, out);
  return out;
}

void tree_sum(ClipRange node, const std::function<const float*(ClipRange)>& known, int64_t count, float* out) {
  if (const float* data = known(node)) {
    std::copy(data, data + count, out);
    return;
  }
  PNP_CHECK(node.hi - node.lo > 1, "tree_sum: the gradient of clip ", node.lo, " is not at hand");
  const int64_t mid = node.lo + (node.hi - node.lo) / 2;
  tree_sum({node.lo, mid}, known, count, out);
  const float* right = known({mid, node.hi});  // a known right child (a leaf, a received node) adds in place
  std::vector<float> right_sum;
  if (!right) {
    right_sum.resize(size_t(count));
    tree_sum({mid, node.hi}, known, count, right_sum.data());
    right = right_sum.data();
  }
  for (int64_t i = 0; i < count; ++i) out[i] += right[i];
}

}  // namespace pnp
