// Ops that move elements without arithmetic. Each backward moves the gradient back the same way.
//   reshape(x, shape)          a view: y shares x's storage; dx = g reshaped
//   permute(x, dims)           y[i_dims[0], ...] = x[i_0, ...]; dx = permute(g, inverse dims)
//   transpose(x, a, b)         permute swapping two axes
//   concat(xs, axis)           joined along an existing axis; dx_k = the k-th slab of g
//   stack(xs, axis)            joined along a new axis
//   slice(x, axis, start, end, step)  y = x[..., start:end:step, ...]; dx scatters g back (0 elsewhere)
//   unstack(x, axis)           {x[..., 0, ...], x[..., 1, ...], ...}; dx = stack of the gradients
#pragma once

#include <vector>

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> reshape(const Var<T>& x, const Shape& shape);
template <class T>
Var<T> flatten(const Var<T>& x) {
  return reshape(x, {x.numel()});
}
template <class T>
Var<T> unsqueeze(const Var<T>& x, int64_t axis);
template <class T>
Var<T> squeeze(const Var<T>& x, int64_t axis);
template <class T>
Var<T> permute(const Var<T>& x, const std::vector<int64_t>& dims);
template <class T>
Var<T> transpose(const Var<T>& x, int64_t axis_a = -2, int64_t axis_b = -1);
template <class T>
Var<T> concat(const std::vector<Var<T>>& xs, int64_t axis);
template <class T>
Var<T> stack(const std::vector<Var<T>>& xs, int64_t axis);
template <class T>
Var<T> slice(const Var<T>& x, int64_t axis, int64_t start, int64_t end, int64_t step = 1);
// The inverse of stack: the slices x[..., i, ...] along `axis` (which is dropped), as one
// multi-output op whose backward assembles the input gradient once (cheaper than many slices).
template <class T>
std::vector<Var<T>> unstack(const Var<T>& x, int64_t axis);

// Plain-tensor permutation (used by ops and layers).
template <class T>
Tensor<T> permute_tensor(const Tensor<T>& x, const std::vector<int64_t>& dims);

}  // namespace pnp
