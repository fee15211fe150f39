// Parameter initialisation, in place and outside the tape (callers hold no recorded values).
// The formulas are PyTorch's (torch.nn.init), so a layer starts from the same distribution:
//   uniform(t, lo, hi); normal(t, mean, std); constant(t, v)
//   kaiming_uniform(t, fan_in, a): bound = sqrt(6 / ((1 + a^2) fan_in)); with a = sqrt(5)
//     (PyTorch's default for Linear and Conv2d weights) bound = 1 / sqrt(fan_in)
//   kaiming_normal(t, fan_in): std = sqrt(2 / fan_in)
//   xavier_uniform(t, fan_in, fan_out): bound = sqrt(6 / (fan_in + fan_out))
#pragma once

#include "autograd/rng.h"
#include "autograd/tensor.h"

namespace pnp::init {

template <class T> void uniform(Tensor<T>& t, Rng& rng, double lo, double hi);
template <class T> void normal(Tensor<T>& t, Rng& rng, double mean, double stddev);
template <class T> void constant(Tensor<T>& t, double value);
template <class T> void kaiming_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, double a = 2.23606797749979);
template <class T> void kaiming_normal(Tensor<T>& t, Rng& rng, int64_t fan_in);
template <class T> void xavier_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, int64_t fan_out);

// The generator layers draw their initial values from when none is given: seeded with 0 at
// start-up, reseeded by set_default_seed (so one seed gives one model).
Rng& default_rng();
void set_default_seed(uint64_t seed);

}  // namespace pnp::init
