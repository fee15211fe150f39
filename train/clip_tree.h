// The fixed order in which a step's clip gradients add, whatever the number of processes.
//
// Note [Fixed-order gradient sum]: the B clips of a step (train.batch_clips) are the leaves
// 0..B-1 of one binary tree; node [lo, hi) is node [lo, mid) + node [mid, hi) with
// mid = lo + (hi - lo) / 2, added element by element. A process holding clips [lo, hi) sums the
// largest nodes inside its share alone (its frontier, `tree_frontier`); the nodes above are added
// by the owners of the gradient's shards (train/distributed.h) from every process's frontier.
// Float addition is not associative, but every element goes through the same additions in the
// same order at any process count K dividing B, so the summed gradient, and with it every step,
// is the same bit for bit at K = 1, 2, 4 ... With B = 1 the sum is the one clip's gradient.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

namespace pnp {

struct ClipRange {  // a node of the tree: the clips [lo, hi)
  int64_t lo = 0, hi = 0;
  bool operator==(const ClipRange&) const = default;
};

// The largest nodes of the tree over `clips` leaves that lie inside [share.lo, share.hi), in
// clip order; together they cover the share exactly.
std::vector<ClipRange> tree_frontier(int64_t clips, ClipRange share);

// Writes node `node`'s sum of `count` floats to `out`: known(range) gives the data of a node whose
// sum is already at hand (nullptr otherwise); other nodes add their two children. Throws when a
// leaf is not known.
void tree_sum(ClipRange node, const std::function<const float*(ClipRange)>& known, int64_t count, float* out);

}  // namespace pnp
