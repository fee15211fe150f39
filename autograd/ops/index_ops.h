// Ops with integer index or mask inputs (plain IndexTensor / MaskTensor, never variables).
// Every index is bounds-checked; a bad one is an error naming the op, the position and the extent.
//   index_select(x, axis, idx[L])   y = x with axis `axis` replaced by x[..., idx[l], ...]
//                                   dx: g added back at the selected positions (repeats add up)
//   gather(x, axis, idx)            y[p] = x[p with p_axis := idx[p]]  (idx has x's rank; PyTorch gather)
//                                   dx: scatter_add of g
//   scatter_add(base, axis, idx, src)  y = base; y[p with p_axis := idx[p]] += src[p]
//                                   dbase = g; dsrc = gather(g, axis, idx)
//   where(mask, a, b)               y = mask ? a : b (broadcast); da = g mask, db = g (1 - mask)
//   masked_fill(x, mask, value)     y = mask ? value : x; dx = g (1 - mask)
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> index_select(const Var<T>& x, int64_t axis, const IndexTensor& index);
template <class T>
Var<T> gather(const Var<T>& x, int64_t axis, const IndexTensor& index);
template <class T>
Var<T> scatter_add(const Var<T>& base, int64_t axis, const IndexTensor& index, const Var<T>& src);
template <class T>
Var<T> where(const MaskTensor& mask, const Var<T>& a, const Var<T>& b);
template <class T>
Var<T> masked_fill(const Var<T>& x, const MaskTensor& mask, double value);

// Flat positions of the non-zero entries of a mask, in order (e.g. to index_select a subset).
IndexTensor nonzero(const MaskTensor& mask);

// Plain-tensor versions the ops and later modules share.
template <class T>
Tensor<T> gather_tensor(const Tensor<T>& x, int64_t axis, const IndexTensor& index);
template <class T>
void scatter_add_into(Tensor<T>& out, int64_t axis, const IndexTensor& index, const Tensor<T>& src);

}  // namespace pnp
