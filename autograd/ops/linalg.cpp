// matmul and the gemm entry point; see linalg.h.
#include "autograd/ops/linalg.h"

#include <Eigen/Core>

#include "autograd/error.h"
#include "autograd/gemm_kernel.h"
#include "autograd/profiler.h"

namespace pnp {

template <class T>
static void eigen_gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, T alpha, const T* a, int64_t lda, const T* b,
                       int64_t ldb, T beta, T* c, int64_t ldc) {
  using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Stride = Eigen::OuterStride<>;
  using ConstMap = Eigen::Map<const Mat, 0, Stride>;
  Eigen::Map<Mat, 0, Stride> C(c, m, n, Stride(ldc));
  if (beta == T(0))
    C.setZero();
  else if (beta != T(1))
    C *= beta;
  if (k == 0) return;
  const int64_t a_rows = trans_a ? k : m, a_cols = trans_a ? m : k;
  const int64_t b_rows = trans_b ? n : k, b_cols = trans_b ? k : n;
  ConstMap A(a, a_rows, a_cols, Stride(lda));
  ConstMap B(b, b_rows, b_cols, Stride(ldb));
  if (!trans_a && !trans_b)
    C.noalias() += alpha * A * B;
  else if (trans_a && !trans_b)
    C.noalias() += alpha * A.transpose() * B;
  else if (!trans_a && trans_b)
    C.noalias() += alpha * A * B.transpose();
  else
    C.noalias() += alpha * A.transpose() * B.transpose();
}

template <>
void gemm<float>(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda, const float* b,
                 int64_t ldb, float beta, float* c, int64_t ldc) {
  if (m == 0 || n == 0) return;
  profile_add_flops(2.0 * double(m) * double(n) * double(k));  // to the op that called (Note [Profiler])
  if (sgemm_kernel_available() && k > 0) {
    sgemm_packed(trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
    return;
  }
  eigen_gemm<float>(trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

template <>
void gemm<double>(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, double alpha, const double* a, int64_t lda, const double* b,
                  int64_t ldb, double beta, double* c, int64_t ldc) {
  if (m == 0 || n == 0) return;
  profile_add_flops(2.0 * double(m) * double(n) * double(k));
  eigen_gemm<double>(trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

template <class T>
Var<T> matmul(const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("matmul");
  PNP_CHECK(a.dim() >= 2 && b.dim() >= 2, "matmul: inputs must have rank >= 2, got ", shape_str(a.shape()), " and ", shape_str(b.shape()));
  const int64_t m = a.size(-2), k = a.size(-1), n = b.size(-1);
  PNP_CHECK(b.size(-2) == k, "matmul: inner sizes differ: ", shape_str(a.shape()), " x ", shape_str(b.shape()));
  const Shape batch_a(a.shape().begin(), a.shape().end() - 2), batch_b(b.shape().begin(), b.shape().end() - 2);
  PNP_CHECK(batch_a == batch_b || batch_a.empty() || batch_b.empty(), "matmul: batch axes differ: ", shape_str(a.shape()), " x ",
            shape_str(b.shape()), " (they must match, or one input must be 2-D)");
  const Shape batch = batch_a.empty() ? batch_b : batch_a;
  const int64_t batches = shape_numel(batch);
  Shape out_shape = batch;
  out_shape.push_back(m);
  out_shape.push_back(n);
  Tensor<T> y = Tensor<T>::empty(out_shape);
  const int64_t sa = batch_a.empty() ? 0 : m * k, sb = batch_b.empty() ? 0 : k * n;
  if (sb == 0) {  // b shared: one product with the batch folded into M
    gemm<T>(false, false, batches * m, n, k, T(1), a.value().data(), k, b.value().data(), n, T(0), y.data(), n);
  } else {
    for (int64_t i = 0; i < batches; ++i)
      gemm<T>(false, false, m, n, k, T(1), a.value().data() + i * sa, k, b.value().data() + i * sb, n, T(0), y.data() + i * m * n, n);
  }
  Tensor<T> av = b.requires_grad() ? a.value() : Tensor<T>();
  Tensor<T> bv = a.requires_grad() ? b.value() : Tensor<T>();
  Shape a_shape = a.shape(), b_shape = b.shape();
  return record_op<T>(
      "matmul", std::move(y), {&a, &b}, [av, bv, a_shape, b_shape, m, n, k, sa, sb, batches](const Tensor<T>& g, GradSink<T>& sink) {
        if (sink.needs(0)) {  // da = g b^T
          Tensor<T> da = Tensor<T>::empty(a_shape);
          if (sb == 0) {
            gemm<T>(false, true, batches * m, k, n, T(1), g.data(), n, bv.data(), n, T(0), da.data(), k);
          } else if (sa == 0) {
            for (int64_t i = 0; i < batches; ++i)
              gemm<T>(false, true, m, k, n, T(1), g.data() + i * m * n, n, bv.data() + i * sb, n, T(i > 0), da.data(), k);
          } else {
            for (int64_t i = 0; i < batches; ++i)
              gemm<T>(false, true, m, k, n, T(1), g.data() + i * m * n, n, bv.data() + i * sb, n, T(0), da.data() + i * sa, k);
          }
          sink.add(0, std::move(da));
        }
        if (sink.needs(1)) {  // db = a^T g
          Tensor<T> db = Tensor<T>::empty(b_shape);
          if (sb == 0) {
            gemm<T>(true, false, k, n, batches * m, T(1), av.data(), k, g.data(), n, T(0), db.data(), n);
          } else {
            for (int64_t i = 0; i < batches; ++i)
              gemm<T>(true, false, k, n, m, T(1), av.data() + i * sa, k, g.data() + i * m * n, n, T(0), db.data() + i * sb, n);
          }
          sink.add(1, std::move(db));
        }
      });
}

template Var<float> matmul(const Var<float>&, const Var<float>&);
template Var<double> matmul(const Var<double>&, const Var<double>&);

}  // namespace pnp
