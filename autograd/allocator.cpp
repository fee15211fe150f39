// Caching allocator; see allocator.h and Note [Memory reuse].
#include "autograd/allocator.h"

#include <cstdlib>
#include <cstring>
#include <new>

#include "autograd/runtime.h"

namespace pnp {

CachingAllocator& CachingAllocator::instance() {
  static CachingAllocator* allocator = new CachingAllocator();  // never destroyed: tensors in statics may outlive main
  return *allocator;
}

CachingAllocator::CachingAllocator() {
  runtime_init();
  size_t limit_mb = 8192;
  if (const char* env = std::getenv("PNP_ALLOCATOR_CACHE_LIMIT_MB")) limit_mb = std::strtoull(env, nullptr, 10);
  cache_limit_ = limit_mb << 20;
}

size_t CachingAllocator::round_size(size_t bytes) {
  if (bytes == 0) bytes = 1;
  if (bytes <= 4096) return (bytes + 63) & ~size_t(63);
  size_t power = 4096;
  while (power * 2 < bytes) power *= 2;
  const size_t step = power / 4;  // bytes lies in (power, 2 * power]
  return (bytes + step - 1) / step * step;
}

void* CachingAllocator::allocate(size_t bytes) {
  const size_t size = round_size(bytes);
  void* ptr = nullptr;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.allocations;
    if (caching_) {
      auto it = free_lists_.find(size);
      if (it != free_lists_.end() && !it->second.empty()) {
        ptr = it->second.back();
        it->second.pop_back();
        ++stats_.cache_hits;
        stats_.bytes_cached -= int64_t(size);
      }
    }
    stats_.bytes_in_use += int64_t(size);
    if (stats_.bytes_in_use > stats_.peak_bytes_in_use) stats_.peak_bytes_in_use = stats_.bytes_in_use;
  }
  if (!ptr) {
    ptr = std::aligned_alloc(64, size);
    if (!ptr) {
      std::lock_guard<std::mutex> lock(mutex_);
      release_cached_locked();
      ptr = std::aligned_alloc(64, size);
      if (!ptr) throw std::bad_alloc();
    }
  }
  if (poison_) std::memset(ptr, 0xFF, size);
  return ptr;
}

void CachingAllocator::deallocate(void* ptr, size_t bytes) {
  if (!ptr) return;
  const size_t size = round_size(bytes);
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.bytes_in_use -= int64_t(size);
  if (!caching_) {
    std::free(ptr);
    return;
  }
  if (size_t(stats_.bytes_cached) + size > cache_limit_) release_cached_locked();
  free_lists_[size].push_back(ptr);
  stats_.bytes_cached += int64_t(size);
}

void CachingAllocator::release_cached_locked() {
  for (auto& [size, list] : free_lists_) {
    for (void* p : list) std::free(p);
    list.clear();
  }
  stats_.bytes_cached = 0;
}

void CachingAllocator::empty_cache() {
  std::lock_guard<std::mutex> lock(mutex_);
  release_cached_locked();
}

AllocatorStats CachingAllocator::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void CachingAllocator::reset_peak() {
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.peak_bytes_in_use = stats_.bytes_in_use;
}

void CachingAllocator::set_caching(bool enabled) {
  std::lock_guard<std::mutex> lock(mutex_);
  caching_ = enabled;
  if (!enabled) release_cached_locked();
}

bool CachingAllocator::caching() const { return caching_; }
void CachingAllocator::set_poison(bool enabled) { poison_ = enabled; }
bool CachingAllocator::poison() const { return poison_; }

void CachingAllocator::set_cache_limit(size_t bytes) {
  std::lock_guard<std::mutex> lock(mutex_);
  cache_limit_ = bytes;
}

PoisonGuard::PoisonGuard() : previous_(CachingAllocator::instance().poison()) { CachingAllocator::instance().set_poison(true); }
PoisonGuard::~PoisonGuard() { CachingAllocator::instance().set_poison(previous_); }

}  // namespace pnp
