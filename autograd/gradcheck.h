// gradcheck: central finite differences in double against the analytic backward.
//
// For each input: the whole Jacobian when it is small (numel_in * numel_out <= max_full),
// otherwise random projections v^T J u. It also checks that backward accumulates
// (grad = previous grad + new) and that every gradient entry is written: the analytic
// passes run under PoisonGuard, so an entry a kernel forgot to write is NaN. A failure
// names the check, the output and input, the index and both values.
// Defaults follow PyTorch's gradcheck for double: eps 1e-6, atol 1e-5, rtol 1e-3.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "autograd/var.h"

namespace pnp {

struct GradcheckOptions {
  double eps = 1e-6;
  double atol = 1e-5;
  double rtol = 1e-3;
  int64_t max_full = 40000;  // numel_in * numel_out up to which the whole Jacobian is compared
  int projections = 3;       // random v^T J u checks per input otherwise
  uint64_t seed = 7;
  std::vector<std::string> input_names;  // optional, for messages
  std::vector<bool> differentiable;      // optional: false skips an input (e.g. a constant)
};

struct GradcheckResult {
  bool ok = true;
  std::string message;  // empty when ok
  int64_t comparisons = 0;
};

using GradcheckFn = std::function<Var<double>(const std::vector<Var<double>>&)>;

GradcheckResult gradcheck(const std::string& name, const GradcheckFn& fn, const std::vector<Tensor<double>>& inputs,
                          const GradcheckOptions& options = {});

}  // namespace pnp
