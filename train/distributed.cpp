// The MPI world and the fixed-order gradient sum across it; see distributed.h.
#include "train/distributed.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include "autograd/error.h"

#ifdef PNP_HAVE_MPI
#define OMPI_SKIP_MPICXX 1  // the C API alone: no deprecated C++ bindings
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace pnp {

namespace {

const Distributed* the_world = nullptr;

// The world's size as the launcher (OpenMPI's mpirun, or a PMI launcher) announces it; 0 when
// this process was not started by one.
int launcher_world_size() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
    if (const char* value = std::getenv(name)) return std::max(1, std::atoi(value));
  return 0;
}

#ifdef PNP_HAVE_MPI
// Polls the requests until all are done (true) or the deadline passes (false; they stay pending).
bool wait_until_done(std::vector<MPI_Request>& requests, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  for (int polls = 0;; ++polls) {
    int done = 0;
    MPI_Testall(int(requests.size()), requests.data(), &done, MPI_STATUSES_IGNORE);
    if (done) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    if (polls > 1000) std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
}

// The ranks (of 1..size-1, request r-1 from rank r) whose request is still pending, e.g. "1, 3".
std::string pending_ranks(std::vector<MPI_Request>& requests) {
  std::string out;
  for (size_t i = 0; i < requests.size(); ++i) {
    int done = 0;
    MPI_Test(&requests[i], &done, MPI_STATUS_IGNORE);
    if (!done) out += (out.empty() ? "" : ", ") + std::to_string(i + 1);
  }
  return out;
}
#endif

}  // namespace

Distributed::Distributed(int& argc, char**& argv) {
  const int launched = launcher_world_size();
#ifdef PNP_HAVE_MPI
  if (launched > 0) {
    int provided = 0;
    MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);  // only the main thread calls MPI
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
    joined_mpi_ = true;
  }
#else
  (void)argc, (void)argv;
  if (launched > 1) {
    std::fprintf(stderr,
                 "pnp_train: started by mpirun with %d processes, but this build has no MPI: each would train the whole run "
                 "alone. Install libopenmpi-dev and configure with cmake -DPNP_MPI=ON, or run without mpirun.\n",
                 launched);
    std::exit(2);
  }
#endif
  the_world = this;
}

Distributed::~Distributed() {
  if (the_world == this) the_world = nullptr;
#ifdef PNP_HAVE_MPI
  if (joined_mpi_) MPI_Finalize();
#endif
}

const Distributed& Distributed::world() {
  static const Distributed alone;
  return the_world ? *the_world : alone;
}

std::string Distributed::who() const { return size_ > 1 ? detail::concat("rank ", rank_, " of ", size_) : std::string(); }

void Distributed::fail(const std::string& message) const {
  std::fprintf(stderr, "pnp_train%s: %s\n", size_ > 1 ? (" (" + who() + ")").c_str() : "", message.c_str());
  std::fflush(stderr);
#ifdef PNP_HAVE_MPI
  if (joined_mpi_) MPI_Abort(MPI_COMM_WORLD, 1);
#endif
  std::exit(1);
}

void Distributed::barrier() const {
#ifdef PNP_HAVE_MPI
  if (size_ > 1) MPI_Barrier(MPI_COMM_WORLD);
#endif
}

void Distributed::rendezvous(const std::string& what, int64_t step, double timeout_s) const {
  if (size_ == 1) return;
#ifdef PNP_HAVE_MPI
  constexpr int arrive_tag = 7101, go_tag = 7102;
  long long mine = step;
  if (rank_ == 0) {
    std::vector<long long> steps(size_t(size_), -1);
    std::vector<MPI_Request> arrivals(static_cast<size_t>(size_ - 1));
    for (int r = 1; r < size_; ++r) MPI_Irecv(&steps[size_t(r)], 1, MPI_LONG_LONG, r, arrive_tag, MPI_COMM_WORLD, &arrivals[size_t(r - 1)]);
    if (!wait_until_done(arrivals, timeout_s))
      fail(detail::concat("rank(s) ", pending_ranks(arrivals), " did not reach ", what, " of step ", step, " within ", timeout_s,
                          " s (train.collective_timeout_s): that rank hangs, or is far slower than the others. Stopping the job."));
    for (int r = 1; r < size_; ++r)
      if (steps[size_t(r)] != step)
        fail(detail::concat("rank ", r, " reached ", what, " of step ", steps[size_t(r)], ", rank 0 that of step ", step,
                            ": the ranks run different steps"));
    std::vector<MPI_Request> gos(static_cast<size_t>(size_ - 1));
    for (int r = 1; r < size_; ++r) MPI_Isend(&mine, 1, MPI_LONG_LONG, r, go_tag, MPI_COMM_WORLD, &gos[size_t(r - 1)]);
    if (!wait_until_done(gos, timeout_s))
      fail(detail::concat("rank(s) ", pending_ranks(gos), " did not take rank 0's go at ", what, " of step ", step));
  } else {
    long long go = -1;
    std::vector<MPI_Request> requests(2);
    MPI_Isend(&mine, 1, MPI_LONG_LONG, 0, arrive_tag, MPI_COMM_WORLD, &requests[0]);
    MPI_Irecv(&go, 1, MPI_LONG_LONG, 0, go_tag, MPI_COMM_WORLD, &requests[1]);
    // Longer than rank 0's deadline, so that a rank which hangs is named by rank 0 first.
    if (!wait_until_done(requests, 2 * timeout_s + 5))
      fail(detail::concat("rank 0 did not answer at ", what, " of step ", step, " within ", 2 * timeout_s + 5,
                          " s: rank 0 hangs (a rank it waits on would have been named by it). Stopping the job."));
  }
#else
  (void)what, (void)step, (void)timeout_s;
#endif
}

std::vector<std::string> Distributed::allgather(const std::string& mine, double timeout_s) const {
  if (size_ == 1) return {mine};
  std::vector<std::string> out;
#ifdef PNP_HAVE_MPI
  int length = int(mine.size());
  std::vector<int> lengths(static_cast<size_t>(size_)), displs(static_cast<size_t>(size_));
  std::vector<MPI_Request> request(1);
  MPI_Iallgather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, MPI_COMM_WORLD, &request[0]);
  if (!wait_until_done(request, timeout_s)) fail("another rank did not answer the gather of the loss terms (it hangs or died)");
  int total = 0;
  for (int r = 0; r < size_; ++r) displs[size_t(r)] = total, total += lengths[size_t(r)];
  std::string all(size_t(total), '\0');
  MPI_Iallgatherv(mine.data(), length, MPI_CHAR, all.data(), lengths.data(), displs.data(), MPI_CHAR, MPI_COMM_WORLD, &request[0]);
  if (!wait_until_done(request, timeout_s)) fail("another rank did not answer the gather of the loss terms (it hangs or died)");
  for (int r = 0; r < size_; ++r) out.push_back(all.substr(size_t(displs[size_t(r)]), size_t(lengths[size_t(r)])));
#else
  (void)timeout_s;
#endif
  return out;
}

ClipGradients::ClipGradients(std::vector<Var<float>*> params, int64_t batch_clips, const Distributed& world, int64_t bucket_floats)
    : params_(std::move(params)), batch_(batch_clips), bucket_floats_(std::max<int64_t>(1, bucket_floats)), world_(world) {
  PNP_CHECK(batch_ >= 1 && batch_ % world.size() == 0, "'train.batch_clips' (", batch_, ") must be a multiple of the number of processes (",
            world.size(), "): each takes the same number of a step's clips");
  for (const Var<float>* p : params_) offsets_.push_back(total_), total_ += p->numel();
  leaves_.resize(size_t(batch_ / world.size()));
  touched_.assign(params_.size(), 0);
}

ClipRange ClipGradients::share_of(int rank) const {
  const int64_t per_rank = batch_ / world_.size();
  return {rank * per_rank, (rank + 1) * per_rank};
}

void ClipGradients::take(int64_t clip) {
  const ClipRange mine = share();
  PNP_CHECK(clip >= mine.lo && clip < mine.hi, "ClipGradients::take: clip ", clip, " is not in this rank's share [", mine.lo, ", ", mine.hi,
            ")");
  std::vector<float>& leaf = leaves_[size_t(clip - mine.lo)];
  leaf.assign(size_t(total_), 0.0f);
  for (size_t i = 0; i < params_.size(); ++i) {
    Var<float>& p = *params_[i];
    if (!p.has_grad()) continue;
    std::copy(p.grad().data(), p.grad().data() + p.numel(), leaf.begin() + offsets_[i]);
    touched_[i] = 1;
    p.zero_grad();
  }
}

void ClipGradients::write_back(const std::vector<float>& sum) {
  for (size_t i = 0; i < params_.size(); ++i) {
    if (touched_[i]) params_[i]->set_grad(Tensor<float>::from_data(params_[i]->shape(), sum.data() + offsets_[i]));
    touched_[i] = 0;
  }
}

namespace {

// Shard s of K of the bucket [lo, hi): elements [lo + (hi - lo) s / K, lo + (hi - lo) (s + 1) / K).
int64_t shard_start(int64_t lo, int64_t hi, int s, int k) { return lo + (hi - lo) * s / k; }

}  // namespace

int64_t ClipGradients::bytes_sent_per_step() const {
  const int k = world_.size(), me = world_.rank();
  if (k == 1) return 0;
  const int64_t nodes = int64_t(tree_frontier(batch_, share()).size());
  int64_t floats = 0;
  for (int64_t lo = 0; lo < total_; lo += bucket_floats_) {
    const int64_t hi = std::min(total_, lo + bucket_floats_);
    const int64_t own = shard_start(lo, hi, me + 1, k) - shard_start(lo, hi, me, k);
    floats += nodes * (hi - lo - own) + own * (k - 1);  // the frontier's other shards, then this rank's shard to every other rank
  }
  return floats * int64_t(sizeof(float));
}

void ClipGradients::reduce(int64_t step, double timeout_s) {
  const ClipRange mine = share();
  const auto leaf = [&](ClipRange r) -> const float* {
    return r.hi - r.lo == 1 && r.lo >= mine.lo && r.lo < mine.hi ? leaves_[size_t(r.lo - mine.lo)].data() : nullptr;
  };
  const std::vector<ClipRange> frontier = tree_frontier(batch_, mine);
  std::vector<std::vector<float>> node_sums(frontier.size(), std::vector<float>(size_t(total_)));  // [frontier nodes][total_]
  for (size_t f = 0; f < frontier.size(); ++f) tree_sum(frontier[f], leaf, total_, node_sums[f].data());
  if (world_.size() == 1) {  // the share is the whole tree: its one frontier node is the root
    write_back(node_sums[0]);
    return;
  }
#ifdef PNP_HAVE_MPI
  const int k = world_.size(), me = world_.rank();
  const auto stop = [&](const char* what) {
    world_.fail(detail::concat("another rank stopped answering during ", what, " of step ", step, " (waited ", timeout_s,
                               " s, train.collective_timeout_s): it hangs or died"));
  };
  std::vector<MPI_Request> request(1);
  std::vector<uint8_t> any(touched_.size());  // parameters some clip of some rank reached
  MPI_Iallreduce(touched_.data(), any.data(), int(any.size()), MPI_UNSIGNED_CHAR, MPI_BOR, MPI_COMM_WORLD, &request[0]);
  if (!wait_until_done(request, timeout_s)) stop("the exchange of which parameters have gradients");
  touched_ = any;

  std::vector<std::vector<ClipRange>> frontiers;  // every rank's frontier, as that rank computes it
  for (int q = 0; q < k; ++q) frontiers.push_back(tree_frontier(batch_, share_of(q)));
  struct Bucket {
    int64_t lo = 0, hi = 0;
    std::vector<int> send_counts, send_displs, recv_counts, recv_displs, shard_counts, shard_displs;
    std::vector<float> send, recv, shard;
  };
  const size_t bucket_count = size_t((total_ + bucket_floats_ - 1) / bucket_floats_);
  std::vector<Bucket> buckets;  // reserved: MPI holds pointers into each bucket's buffers until its requests finish
  std::vector<MPI_Request> exchanges, gathers;
  buckets.reserve(bucket_count), exchanges.reserve(bucket_count), gathers.reserve(bucket_count);
  for (int64_t lo = 0; lo < total_; lo += bucket_floats_) {  // every bucket's exchange in flight at once
    Bucket& b = buckets.emplace_back();
    b.lo = lo, b.hi = std::min(total_, lo + bucket_floats_);
    const int64_t own = shard_start(b.lo, b.hi, me + 1, k) - shard_start(b.lo, b.hi, me, k);
    for (int q = 0; q < k; ++q) {
      const int64_t s0 = shard_start(b.lo, b.hi, q, k), s1 = shard_start(b.lo, b.hi, q + 1, k);
      b.send_displs.push_back(int(b.send.size()));
      for (const std::vector<float>& node : node_sums) b.send.insert(b.send.end(), node.begin() + s0, node.begin() + s1);
      b.send_counts.push_back(int(b.send.size()) - b.send_displs.back());
      b.recv_displs.push_back(q == 0 ? 0 : b.recv_displs.back() + b.recv_counts.back());
      b.recv_counts.push_back(int(int64_t(frontiers[size_t(q)].size()) * own));
      b.shard_counts.push_back(int(s1 - s0)), b.shard_displs.push_back(int(s0 - b.lo));
    }
    b.recv.resize(size_t(b.recv_displs.back() + b.recv_counts.back()));
    MPI_Ialltoallv(b.send.data(), b.send_counts.data(), b.send_displs.data(), MPI_FLOAT, b.recv.data(), b.recv_counts.data(),
                   b.recv_displs.data(), MPI_FLOAT, MPI_COMM_WORLD, &exchanges.emplace_back());
  }
  std::vector<float> sum(static_cast<size_t>(total_));
  for (size_t i = 0; i < buckets.size(); ++i) {  // the top of the tree for this rank's shard, bucket by bucket
    Bucket& b = buckets[i];
    std::vector<MPI_Request> one{exchanges[i]};
    if (!wait_until_done(one, timeout_s)) stop("the gradient exchange");
    const int64_t own = b.shard_counts[size_t(me)];
    const auto received = [&](ClipRange r) -> const float* {
      for (int q = 0; q < k; ++q)
        for (size_t j = 0; j < frontiers[size_t(q)].size(); ++j)
          if (frontiers[size_t(q)][j] == r) return b.recv.data() + b.recv_displs[size_t(q)] + int64_t(j) * own;
      return nullptr;
    };
    b.shard.resize(size_t(own));
    tree_sum({0, batch_}, received, own, b.shard.data());
    MPI_Iallgatherv(b.shard.data(), int(own), MPI_FLOAT, sum.data() + b.lo, b.shard_counts.data(), b.shard_displs.data(), MPI_FLOAT,
                    MPI_COMM_WORLD, &gathers.emplace_back());
  }
  if (!wait_until_done(gathers, timeout_s)) stop("the gather of the summed gradient");
  write_back(sum);
#else
  (void)step, (void)timeout_s;
#endif
}

}  // namespace pnp
