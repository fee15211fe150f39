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
void kaiming_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, double a) {
  PNP_CHECK(fan_in > 0, "init::kaiming_uniform: fan_in must be positive");
  const double bound = std::sqrt(6.0 / ((1.0 + a * a) * double(fan_in)));
  uniform(t, rng, -bound, bound);
}

Rng& default_rng() {
  static Rng rng(0);
  return rng;
}

void set_default_seed(uint64_t seed) { default_rng() = Rng(seed); }

#define PNP_INSTANTIATE_INIT(T)                            \
  template void uniform(Tensor<T>&, Rng&, double, double); \
  template void kaiming_uniform(Tensor<T>&, Rng&, int64_t, double);
PNP_INSTANTIATE_INIT(float)
PNP_INSTANTIATE_INIT(double)

}  // namespace pnp::init
