// Reductions over all elements or one axis.
//   sum    y = sum_i x_i                 dx_i = g
//   mean   y = sum_i x_i / n             dx_i = g / n
//   max    y = max_i x_i                 dx_i = g at the first arg-max, 0 elsewhere
//   min    y = min_i x_i                 dx_i = g at the first arg-min, 0 elsewhere
// Whole-tensor reductions give a scalar of shape []; axis reductions drop the axis unless
// keepdim. Ties go to the first index (PyTorch's max(dim) convention).
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> sum(const Var<T>& x);
template <class T>
Var<T> sum(const Var<T>& x, int64_t axis, bool keepdim = false);
template <class T>
Var<T> mean(const Var<T>& x);
template <class T>
Var<T> mean(const Var<T>& x, int64_t axis, bool keepdim = false);
template <class T>
Var<T> max(const Var<T>& x);
template <class T>
Var<T> max(const Var<T>& x, int64_t axis, bool keepdim = false);
template <class T>
Var<T> min(const Var<T>& x);
template <class T>
Var<T> min(const Var<T>& x, int64_t axis, bool keepdim = false);

// Index of the first maximum along `axis` (no gradient): shape of x without the axis.
template <class T>
IndexTensor argmax(const Tensor<T>& x, int64_t axis);

}  // namespace pnp
