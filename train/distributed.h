// Data-parallel training on MPI (pnp_train under mpirun): the process world, and the sum of a
// step's clip gradients across it in the fixed order of Note [Fixed-order gradient sum].
//
// A world is one process unless pnp_train was started by mpirun (the launcher's environment
// names the world's size); built without MPI (cmake -DPNP_MPI=OFF, or no MPI found) it is always
// one process. Rank r of K takes the clips [r B/K, (r+1) B/K) of every step's B clips; the ranks'
// gradients meet in `ClipGradients::reduce`: each rank sums its share's frontier nodes, the
// gradient is cut into buckets and each bucket into K shards, rank s receives every rank's
// frontier nodes of shard s (one alltoall per bucket, all in flight at once), adds the top of the
// tree for its shard, and the shards go back to every rank (one allgather per bucket, posted as
// each bucket's top is done). That moves ~2 (K-1)/K of the gradient per rank and step when each
// share is one node (K a power of two dividing B), as a ring allreduce does.
//
// Faults: every wait has a deadline (train.collective_timeout_s). Before each exchange the ranks
// meet at rank 0 (`rendezvous`), so a rank that hangs or lags is named by rank 0, and a rank 0
// that hangs is named by the others; the job stops with MPI_Abort. A rank that dies stops the job
// through mpirun; an error in one rank stops every rank with `fail`, naming the rank.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "autograd/var.h"
#include "train/clip_tree.h"

namespace pnp {

class Distributed {
 public:
  // Joins the MPI world when started by mpirun (call once, from main, before any thread starts);
  // leaves it when destroyed.
  Distributed(int& argc, char**& argv);
  ~Distributed();
  Distributed(const Distributed&) = delete;
  Distributed& operator=(const Distributed&) = delete;
  // The world made in main, or a world of one process where none was (tests, other tools).
  static const Distributed& world();

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }
  std::string who() const;  // "rank 1 of 2", "" in a world of one

  // Every rank calls it at the same point: returns once all have arrived, or stops the job with
  // a message naming the ranks that did not arrive within timeout_s.
  void rendezvous(const std::string& what, int64_t step, double timeout_s) const;
  // Every rank's string, in rank order (within timeout_s).
  std::vector<std::string> allgather(const std::string& mine, const std::string& what, double timeout_s) const;
  // Waits without a deadline (rank 0 writing the dataset).
  void barrier() const;
  // Prints the message with the rank and stops every process of the job (in a world of one: exits 1).
  [[noreturn]] void fail(const std::string& message) const;

 private:
  Distributed() = default;  // a world of one (world() where main made none)
  int rank_ = 0, size_ = 1;
  bool joined_mpi_ = false;
};

// The gradients of a step's clips on this rank, and their sum over the world.
class ClipGradients {
 public:
  ClipGradients(std::vector<Var<float>*> params, int64_t batch_clips, const Distributed& world, int64_t bucket_floats);
  ClipRange share() const { return share_of(world_.rank()); }
  ClipRange share_of(int rank) const;
  // Moves the parameters' gradients (of clip `clip`, inside this rank's share) into its buffer; the
  // parameters are left without gradients for the next clip's backward.
  void take(int64_t clip);
  // On every rank: each parameter's gradient becomes the sum over all clips in the fixed tree
  // (a parameter no clip reached keeps none). Stops the job when another rank does not answer.
  void reduce(int64_t step, double timeout_s);
  int64_t bytes_sent_per_step() const;  // by this rank in reduce: its frontier shards and its own shard to every other rank

 private:
  void write_back(const std::vector<float>& sum);
  std::vector<Var<float>*> params_;
  std::vector<int64_t> offsets_;  // each parameter's start in the flat gradient
  int64_t total_ = 0, batch_ = 1, bucket_floats_;
  const Distributed& world_;
  std::vector<std::vector<float>> leaves_;     // [share clips][total_]: each clip's flat gradient
  std::vector<uint8_t> taken_;                 // [share clips]: taken since the last reduce
  std::vector<std::vector<float>> node_sums_;  // [frontier nodes][total_]: this rank's sums of its frontier nodes
  std::vector<uint8_t> touched_;               // [parameters]: some clip of this rank gave it a gradient
};

}  // namespace pnp
