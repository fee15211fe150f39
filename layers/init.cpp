// Initialisers; formulas in init.h.
#include "layers/init.h"

#include <cmath>

#include "autograd/error.h"

namespace pnp::init {

template <class T>
void uniform(Tensor<T>& t, Rng& rng, double lo, double hi) {
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = T(rng.uniform(lo, hi));
}

template <class T>
void normal(Tensor<T>& t, Rng& rng, double mean, double stddev) {
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = T(rng.normal(mean, stddev));
}

template <class T>
void constant(Tensor<T>& t, double value) {
  t.fill(T(value));
}

template <class T>
void kaiming_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, double a) {
  PNP_CHECK(fan_in > 0, "init::kaiming_uniform: fan_in must be positive");
  const double bound = std::sqrt(6.0 / ((1.0 + a * a) * double(fan_in)));
  uniform(t, rng, -bound, bound);
}

template <class T>
void kaiming_normal(Tensor<T>& t, Rng& rng, int64_t fan_in) {
  PNP_CHECK(fan_in > 0, "init::kaiming_normal: fan_in must be positive");
  normal(t, rng, 0.0, std::sqrt(2.0 / double(fan_in)));
}

template <class T>
void xavier_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, int64_t fan_out) {
  const double bound = std::sqrt(6.0 / double(fan_in + fan_out));
  uniform(t, rng, -bound, bound);
}

Rng& default_rng() {
  static Rng rng(0);
  return rng;
}

void set_default_seed(uint64_t seed) { default_rng() = Rng(seed); }

#define PNP_INSTANTIATE_INIT(T)                                              \
  template void uniform(Tensor<T>&, Rng&, double, double);                   \
  template void normal(Tensor<T>&, Rng&, double, double);                    \
  template void constant(Tensor<T>&, double);                                \
  template void kaiming_uniform(Tensor<T>&, Rng&, int64_t, double);          \
  template void kaiming_normal(Tensor<T>&, Rng&, int64_t);                   \
  template void xavier_uniform(Tensor<T>&, Rng&, int64_t, int64_t);
PNP_INSTANTIATE_INIT(float)
PNP_INSTANTIATE_INIT(double)

}  // namespace pnp::init
