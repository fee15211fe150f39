// Caching allocator for tensor storage. See Note [Memory reuse] in docs/architecture.md.
//
// The first touch of a fresh 4 KiB page costs ~10 us on our machines, and glibc hands large
// freed blocks back to the kernel, so a tensor allocated per call would pay that every time.
// Freed blocks are kept in free lists bucketed by rounded size and handed out again; a block
// is 64-byte aligned. Thread-safe (one mutex; allocation is rare next to the math).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <unordered_map>
#include <vector>

namespace pnp {

struct AllocatorStats {
  int64_t allocations = 0;  // calls to allocate()
  int64_t cache_hits = 0;   // served from a free list
  int64_t bytes_in_use = 0;
  int64_t bytes_cached = 0;  // held in free lists
  int64_t peak_bytes_in_use = 0;
};

class CachingAllocator {
 public:
  static CachingAllocator& instance();

  void* allocate(size_t bytes);
  void deallocate(void* ptr, size_t bytes);

  // Give every cached block back to the system.
  void empty_cache();
  AllocatorStats stats() const;
  void reset_peak();

  // Caching off: every allocate/deallocate goes to the system (benchmarks compare the two).
  void set_caching(bool enabled);
  bool caching() const;
  // Poison on: every block handed out is filled with NaN bytes (0xFF), so a kernel that
  // forgets to write an element shows up as NaN. gradcheck turns this on. Process-wide: while
  // it is on, allocations of every thread are poisoned (slower, never wrong).
  void set_poison(bool enabled);
  bool poison() const;
  // Cached bytes above this are released (default 8 GiB, env PNP_ALLOCATOR_CACHE_LIMIT_MB).
  void set_cache_limit(size_t bytes);

  // The bucket a request falls in: multiples of 64 B up to 4 KiB, then four buckets per
  // power of two (at most 25% slack).
  static size_t round_size(size_t bytes);

 private:
  CachingAllocator();
  void release_cached_locked();

  mutable std::mutex mutex_;
  std::unordered_map<size_t, std::vector<void*>> free_lists_;
  AllocatorStats stats_;
  std::atomic<bool> caching_{true};
  std::atomic<bool> poison_{false};
  size_t cache_limit_;
};

// RAII: poison mode on for a scope (restores the previous setting).
class PoisonGuard {
 public:
  PoisonGuard();
  ~PoisonGuard();
  PoisonGuard(const PoisonGuard&) = delete;
  PoisonGuard& operator=(const PoisonGuard&) = delete;

 private:
  bool previous_;
};

}  // namespace pnp
