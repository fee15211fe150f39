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
// Spins for the first thousand polls (an exchange usually ends within them), then sleeps between.
bool wait_until_done(MPI_Request* requests, int count, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  for (int polls = 0;; polls = std::min(polls + 1, 1000)) {
    int done = 0;
    MPI_Testall(count, requests, &done, MPI_STATUSES_IGNORE);
    if (done) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    if (polls == 1000) std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
}

bool wait_until_done(std::vector<MPI_Request>& requests, double timeout_s) {
  return wait_until_done(requests.data(), int(requests.size()), timeout_s);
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
    if (provided < MPI_THREAD_FUNNELED)
      fail(
          "this MPI gives no thread support (MPI_THREAD_FUNNELED): pnp_train's loader and OpenMP threads need it; use OpenMPI from Debian");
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

std::vector<std::string> Distributed::allgather(const std::string& mine, const std::string& what, double timeout_s) const {
  if (size_ == 1) return {mine};
  std::vector<std::string> out;
#ifdef PNP_HAVE_MPI
  int length = int(mine.size());
  std::vector<int> lengths(static_cast<size_t>(size_)), displs(static_cast<size_t>(size_));
  std::vector<MPI_Request> request(1);
  MPI_Iallgather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, MPI_COMM_WORLD, &request[0]);
  if (!wait_until_done(request, timeout_s)) fail(detail::concat("another rank did not answer the gather of ", what, " (it hangs or died)"));
  int total = 0;
  for (int r = 0; r < size_; ++r) displs[size_t(r)] = total, total += lengths[size_t(r)];
  std::string all(size_t(total), '\0');
  MPI_Iallgatherv(mine.data(), length, MPI_CHAR, all.data(), lengths.data(), displs.data(), MPI_CHAR, MPI_COMM_WORLD, &request[0]);
  if (!wait_until_done(request, timeout_s)) fail(detail::concat("another rank did not answer the gather of ", what, " (it hangs or died)"));
  for (int r = 0; r < size_; ++r) out.push_back(all.substr(size_t(displs[size_t(r)]), size_t(lengths[size_t(r)])));
#else
  (void)what, (void)timeout_s;
#endif
  return out;
}

ClipGradients::ClipGradients(std::vector<Var<float>*> params, int64_t batch_clips, const Distributed& world, int64_t bucket_floats)
    : params_(std::move(params)), batch_(batch_clips), bucket_floats_(std::max<int64_t>(1, bucket_floats)), world_(world) {
  PNP_CHECK(batch_ >= 1 && batch_ % world.size() == 0, "'train.batch_clips' (", batch_, ") must be a multiple of the number of processes (",
            world.size(), "): each takes the same number of a step's clips");
  for (const Var<float>* p : params_) offsets_.push_back(total_), total_ += p->numel();
  leaves_.resize(size_t(batch_ / world.size()));
  taken_.assign(leaves_.size(), 0);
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
  taken_[size_t(clip - mine.lo)] = 1;
  if (batch_ == 1 && world_.size() == 1) return;  // the one clip's gradient is the sum: it stays where backward left it
  std::vector<float>& leaf = leaves_[size_t(clip - mine.lo)];
  leaf.assign(size_t(total_), 0.0f);  // the buffer of the last step, reused (fresh pages cost ~10 us each)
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

#ifdef PNP_HAVE_MPI
// One bucket [lo, hi) of the flat gradient in the exchange of ClipGradients::reduce.
struct Bucket {
  int64_t lo = 0, hi = 0;
  std::vector<int> send_counts, send_displs;    // per destination rank
  std::vector<int> recv_counts, recv_displs;    // per source rank
  std::vector<int> shard_counts, shard_displs;  // per rank: its shard of [lo, hi), from lo
  std::vector<float> send;                      // [destination rank q][this rank's frontier nodes][shard q]
  std::vector<float> recv;                      // [source rank q][q's frontier nodes][this rank's shard]
  std::vector<float> shard;                     // [this rank's shard]: the tree's sum over all clips
};

// Packs this rank's frontier sums for every shard of the bucket and posts its alltoall.
void post_exchange(Bucket& bucket, const std::vector<std::vector<float>>& node_sums, const std::vector<std::vector<ClipRange>>& frontiers,
                   int rank, MPI_Request* request) {
  const int ranks = int(frontiers.size());
  const int64_t own = shard_start(bucket.lo, bucket.hi, rank + 1, ranks) - shard_start(bucket.lo, bucket.hi, rank, ranks);
  for (int q = 0; q < ranks; ++q) {
    const int64_t first = shard_start(bucket.lo, bucket.hi, q, ranks), last = shard_start(bucket.lo, bucket.hi, q + 1, ranks);
    bucket.send_displs.push_back(int(bucket.send.size()));
    for (const std::vector<float>& node : node_sums) bucket.send.insert(bucket.send.end(), node.begin() + first, node.begin() + last);
    bucket.send_counts.push_back(int(bucket.send.size()) - bucket.send_displs.back());
    bucket.recv_displs.push_back(q == 0 ? 0 : bucket.recv_displs.back() + bucket.recv_counts.back());
    bucket.recv_counts.push_back(int(int64_t(frontiers[size_t(q)].size()) * own));
    bucket.shard_counts.push_back(int(last - first)), bucket.shard_displs.push_back(int(first - bucket.lo));
  }
  bucket.recv.resize(size_t(bucket.recv_displs.back() + bucket.recv_counts.back()));
  MPI_Ialltoallv(bucket.send.data(), bucket.send_counts.data(), bucket.send_displs.data(), MPI_FLOAT, bucket.recv.data(),
                 bucket.recv_counts.data(), bucket.recv_displs.data(), MPI_FLOAT, MPI_COMM_WORLD, request);
}

// The top of the tree over all `clips` for this rank's shard of the bucket, from every rank's
// frontier sums received.
void sum_shard(Bucket& bucket, const std::vector<std::vector<ClipRange>>& frontiers, int64_t clips, int rank) {
  const int64_t own = bucket.shard_counts[size_t(rank)];
  bucket.shard.resize(size_t(own));
  if (own == 0) return;  // a bucket of fewer floats than ranks
  const auto received = [&](ClipRange node) -> const float* {
    for (size_t q = 0; q < frontiers.size(); ++q)
      for (size_t j = 0; j < frontiers[q].size(); ++j)
        if (frontiers[q][j] == node) return bucket.recv.data() + bucket.recv_displs[q] + int64_t(j) * own;
    return nullptr;
  };
  tree_sum({0, clips}, received, own, bucket.shard.data());
}
#endif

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
  for (int64_t clip = mine.lo; clip < mine.hi; ++clip)
    PNP_CHECK(taken_[size_t(clip - mine.lo)], "ClipGradients::reduce: clip ", clip, "'s gradient was not taken this step");
  if (batch_ == 1 && world_.size() == 1) {
    taken_[0] = 0;
    return;
  }
  const auto leaf = [&](ClipRange r) -> const float* {
    return r.hi - r.lo == 1 && r.lo >= mine.lo && r.lo < mine.hi ? leaves_[size_t(r.lo - mine.lo)].data() : nullptr;
  };
  const std::vector<ClipRange> frontier = tree_frontier(batch_, mine);
  std::vector<std::vector<float>>& node_sums = node_sums_;  // [frontier nodes][total_], reused from step to step
  node_sums.resize(frontier.size());
  for (size_t f = 0; f < frontier.size(); ++f) {
    node_sums[f].resize(size_t(total_));
    tree_sum(frontier[f], leaf, total_, node_sums[f].data());
  }
  taken_.assign(taken_.size(), 0);
  if (world_.size() == 1) {  // the share is the whole tree: its one frontier node is the root
    write_back(node_sums[0]);
    return;
  }
#ifdef PNP_HAVE_MPI
  const auto stop = [&](const char* what) {
    world_.fail(detail::concat("another rank stopped answering during ", what, " of step ", step, " (waited ", timeout_s,
                               " s, train.collective_timeout_s): it hangs or died"));
  };
  MPI_Request request;
  std::vector<uint8_t> touched_anywhere(touched_.size());  // [parameters]: some clip of some rank reached it
  MPI_Iallreduce(touched_.data(), touched_anywhere.data(), int(touched_.size()), MPI_UNSIGNED_CHAR, MPI_BOR, MPI_COMM_WORLD, &request);
  if (!wait_until_done(&request, 1, timeout_s)) stop("the exchange of which parameters have gradients");
  touched_ = touched_anywhere;

  std::vector<std::vector<ClipRange>> frontiers;  // [ranks][their frontier nodes], as each rank computes its own
  for (int q = 0; q < world_.size(); ++q) frontiers.push_back(tree_frontier(batch_, share_of(q)));
  const size_t bucket_count = size_t((total_ + bucket_floats_ - 1) / bucket_floats_);
  std::vector<Bucket> buckets(bucket_count);  // never resized: MPI holds pointers into their buffers until the requests finish
  std::vector<MPI_Request> exchanges(bucket_count), gathers(bucket_count);
  for (size_t i = 0; i < bucket_count; ++i) {  // every bucket's exchange in flight at once
    buckets[i].lo = int64_t(i) * bucket_floats_, buckets[i].hi = std::min(total_, buckets[i].lo + bucket_floats_);
    post_exchange(buckets[i], node_sums, frontiers, world_.rank(), &exchanges[i]);
  }
  std::vector<float> sum(static_cast<size_t>(total_));  // [total_]: the gradient summed over every clip
  for (size_t i = 0; i < bucket_count; ++i) {           // each bucket's shard as soon as its exchange is in, then its gather
    Bucket& bucket = buckets[i];
    if (!wait_until_done(&exchanges[i], 1, timeout_s)) stop("the gradient exchange");
    sum_shard(bucket, frontiers, batch_, world_.rank());
    MPI_Iallgatherv(bucket.shard.data(), int(bucket.shard.size()), MPI_FLOAT, sum.data() + bucket.lo, bucket.shard_counts.data(),
                    bucket.shard_displs.data(), MPI_FLOAT, MPI_COMM_WORLD, &gathers[i]);
  }
  if (!wait_until_done(gathers.data(), int(gathers.size()), timeout_s)) stop("the gather of the summed gradient");
  write_back(sum);
#else
  (void)step, (void)timeout_s;
#endif
}

}  // namespace pnp
