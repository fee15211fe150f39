// Parameter initialisation, in place and outside the tape (callers hold no recorded values).
// The formulas are PyTorch's (torch.nn.init), so a layer starts from the same distribution:
//   uniform(t, lo, hi)
//   kaiming_uniform(t, fan_in, a): bound = sqrt(6 / ((1 + a^2) fan_in)); with a = sqrt(5)
//     (PyTorch's default for Linear and Conv2d weights) bound = 1 / sqrt(fan_in)
#pragma once

#include "autograd/rng.h"
#include "autograd/tensor.h"

namespace pnp::init {

template <class T>
void uniform(Tensor<T>& t, Rng& rng, double lo, double hi);
template <class T>
void kaiming_uniform(Tensor<T>& t, Rng& rng, int64_t fan_in, double a = 2.23606797749979);

// The generator layers draw their initial values from when none is given: seeded with 0 at
// start-up, reseeded by set_default_seed (so one seed gives one model).
Rng& default_rng();
void set_default_seed(uint64_t seed);

}  // namespace pnp::init
