// Matrix products.
//   matmul(a [..., M, K], b [..., K, N]) -> [..., M, N]     da = g b^T, db = a^T g
// Batch axes must match, or one side is 2-D (then it is shared by every batch entry and its
// gradient sums over the batch).
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> matmul(const Var<T>& a, const Var<T>& b);

// C = alpha op(A) op(B) + beta C, all row-major with leading dimensions (elements per row).
// op(X) = X^T when trans_x. beta == 0 ignores C's old contents (it may hold NaN).
// float: our packed AVX-512 kernel when the CPU has it (Note [GEMM kernel]), else Eigen.
template <class T>
void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, T alpha, const T* a, int64_t lda, const T* b, int64_t ldb, T beta,
          T* c, int64_t ldc);

}  // namespace pnp
