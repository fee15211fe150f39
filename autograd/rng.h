// The project's random number generator: xoshiro256** seeded through splitmix64. One seed
// gives one stream on every machine (no std::*_distribution, whose output is implementation
// defined). The state is four words, so checkpoints can save and restore it exactly.
#pragma once

#include <array>
#include <cstdint>

namespace pnp {

class Rng {
 public:
  explicit Rng(uint64_t seed = 0);

  uint64_t next_u64();
  double uniform();                      // [0, 1) with 53 random bits
  double uniform(double lo, double hi);  // [lo, hi)
  double normal();                       // standard normal (Box-Muller, one draw per call)
  double normal(double mean, double stddev);
  int64_t randint(int64_t lo, int64_t hi);  // [lo, hi), unbiased

  std::array<uint64_t, 4> state() const { return state_; }
  void set_state(const std::array<uint64_t, 4>& state) { state_ = state; }

 private:
  std::array<uint64_t, 4> state_;
};

}  // namespace pnp
