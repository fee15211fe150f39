// The packed SGEMM driver and its AVX-512 micro-kernel; see gemm_kernel.h and Note [GEMM kernel].
//
// Blocking (per thread): the B block (KC x NC) stays in L2/L3, the A block (MC x KC) in L2, one
// B micro-panel (KC x NR, 32 KiB) in L1 while every A micro-panel of the block streams past it.
// An A operand read in place (GemmAInPlace) is not packed, and K is blocked by KC_IN_PLACE.
#include "autograd/gemm_kernel.h"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "autograd/error.h"

namespace pnp {

namespace {

constexpr int64_t MR = kGemmMR, NR = kGemmNR;
constexpr int64_t KC = 256, MC = 128, NC = 3072;
// With A read in place (convolutions), K is not cut below this: a C tile is written once instead
// of once per KC block, and the B micro-panel streams from L2 (measured: the forward convolutions
// of the backbones 4-10% faster than with KC).
constexpr int64_t KC_IN_PLACE = 4096;

// One thread's packing buffers, kept for the life of the thread (fresh pages are slow).
struct PackBuffers {
  std::vector<float> a, b;
  float* a_data(size_t n) {
    if (a.size() < n + 16) a.resize(n + 16);
    return align(a.data());
  }
  float* b_data(size_t n) {
    if (b.size() < n + 16) b.resize(n + 16);
    return align(b.data());
  }
  static float* align(float* p) { return reinterpret_cast<float*>((reinterpret_cast<uintptr_t>(p) + 63) & ~uintptr_t(63)); }
};
thread_local PackBuffers pack_buffers;

// C tile [MR x NR] (+)= alpha * A Bp over kc; only the first m_valid rows and n_valid columns
// are written. beta == 0 never reads C. A's element (r, p): a packed panel's (ap[p MR + r]), or
// with kAInPlace read where it lies (a_rows[r][a_offsets[p]], GemmAInPlace): the same products in
// the same order either way.
// c_rows, when given, holds where each row of the tile starts instead of c + r ldc.
// With kPackB, B's rows are read from a row-major source (32 contiguous values a row, ld apart)
// instead of bp, and written packed to bp (the panel's first micro-kernel packs it while it
// computes, so the source's memory latency overlaps the FMAs; the same values, the same bits).
struct BRows {
  const float* src = nullptr;
  int64_t ld = 0;
};
constexpr int64_t kPrefetchRows = 24;  // how far ahead of its reads the packing kernel prefetches B's rows
template <bool kAInPlace, bool kPackB = false>
__attribute__((target("avx512f"))) void micro_kernel_t(int64_t kc, const float* __restrict ap, const float* const* a_rows,
                                                       const int64_t* __restrict a_offsets, const float* __restrict bp, float* c,
                                                       int64_t ldc, float alpha, float beta, int64_t m_valid, int64_t n_valid,
                                                       float* const* c_rows = nullptr, BRows b_rows = {}) {
  __m512 acc[MR][2];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
  // In place: one base pointer per row, so each broadcast is base_r + offset with no chain of
  // address additions between them.
  const float* rows[MR];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) rows[r] = kAInPlace ? a_rows[r] : ap + r;
  for (int64_t p = 0; p < kc; ++p) {
    __m512 b0, b1;
    if (kPackB) {
      const float* row = b_rows.src + p * b_rows.ld;
      _mm_prefetch(reinterpret_cast<const char*>(row + kPrefetchRows * b_rows.ld), _MM_HINT_T0);
      _mm_prefetch(reinterpret_cast<const char*>(row + kPrefetchRows * b_rows.ld + 16), _MM_HINT_T0);
      b0 = _mm512_loadu_ps(row);
      b1 = _mm512_loadu_ps(row + 16);
      _mm512_store_ps(const_cast<float*>(bp), b0);
      _mm512_store_ps(const_cast<float*>(bp) + 16, b1);
    } else {
      b0 = _mm512_load_ps(bp);
      b1 = _mm512_load_ps(bp + 16);
    }
    const int64_t o = kAInPlace ? a_offsets[p] : p * MR;
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
      const __m512 a = _mm512_set1_ps(rows[r][o]);
      acc[r][0] = _mm512_fmadd_ps(a, b0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(a, b1, acc[r][1]);
    }
    bp += NR;
  }
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
  const __mmask16 m0 = n_valid >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << n_valid) - 1);
  const __mmask16 m1 = n_valid >= 32 ? __mmask16(0xFFFF) : n_valid <= 16 ? __mmask16(0) : __mmask16((1u << (n_valid - 16)) - 1);
  for (int64_t r = 0; r < m_valid; ++r) {
    float* row = c_rows ? c_rows[r] : c + r * ldc;
    __m512 x0 = _mm512_mul_ps(acc[r][0], va), x1 = _mm512_mul_ps(acc[r][1], va);
    if (beta != 0.0f) {
      x0 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m0, row), x0);
      x1 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m1, row + 16), x1);
    }
    _mm512_mask_storeu_ps(row, m0, x0);
    _mm512_mask_storeu_ps(row + 16, m1, x1);
  }
}

void micro_kernel(int64_t kc, const float* ap, const float* bp, float* c, int64_t ldc, float alpha, float beta, int64_t m_valid,
                  int64_t n_valid) {
  micro_kernel_t<false>(kc, ap, nullptr, nullptr, bp, c, ldc, alpha, beta, m_valid, n_valid);
}

// The left operand: packed by `pack`, or (pack null) read in place.
struct GemmA {
  const GemmPackA* pack = nullptr;
  GemmAInPlace in_place;
};

bool cpu_has_avx512() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f");
}

// K's block for an operand: KC packed, GemmAInPlace::block_k (default KC_IN_PLACE) in place.
int64_t block_k_of(const GemmA& a) {
  if (a.pack) return KC;
  return a.in_place.block_k > 0 ? a.in_place.block_k : KC_IN_PLACE;
}

// Where row i of an in-place A starts (rows past m - 1 read row m - 1: in bounds, never stored).
const float* in_place_row(const GemmAInPlace& a, int64_t i, int64_t m) {
  i = std::min(i, m - 1);
  if (a.row_offsets) return a.base + a.row_offsets[i];
  const int64_t at = a.row_length > 0 ? (i / a.row_length) * a.row_pitch + i % a.row_length : i;
  return a.base + at * a.stride;
}

// A row-major, untransposed B where it lies (sgemm_packed's): its full 32-wide panels are
// packed by the first micro-kernel that reads them (BRows) instead of in a pass of their own.
struct GemmBSource {
  const float* b = nullptr;
  int64_t ldb = 0;
};

// The whole blocked algorithm over rows [m_begin, m_end) of m and columns [n_begin, n_end).
// `packed_b`: B already packed whole (one block: n <= NC, k <= the block), or null.
void driver_range(int64_t m_begin, int64_t m_end, int64_t m, int64_t n_begin, int64_t n_end, int64_t k, float alpha, const GemmA& a,
                  const GemmPackB& pack_b, const float* packed_b, float beta, float* c, int64_t ldc, const GemmBSource* source) {
  PackBuffers& buffers = pack_buffers;
  for (int64_t jc = n_begin; jc < n_end; jc += NC) {
    const int64_t nc = std::min(NC, n_end - jc);
    const int64_t nc_padded = (nc + NR - 1) / NR * NR;
    const int64_t block_k = block_k_of(a);
    for (int64_t pc = 0; pc < k; pc += block_k) {
      const int64_t kc = std::min(block_k, k - pc);
      const float* bp = packed_b;
      // Fused: full panels packed by the first A micro-panel's kernel, a partial last one here.
      const bool fused = !bp && source && a.pack;
      if (!bp) {
        float* own = buffers.b_data(size_t(kc * nc_padded));
        if (!fused)
          pack_b(pc, kc, jc, nc, own);
        else if (nc % NR != 0)
          pack_b(pc, kc, jc + nc / NR * NR, nc % NR, own + (nc / NR) * kc * NR);
        bp = own;
      }
      const float block_beta = pc == 0 ? beta : 1.0f;
      for (int64_t ic = m_begin; ic < m_end; ic += MC) {
        const int64_t mc = std::min(MC, m_end - ic);
        const int64_t mc_padded = (mc + MR - 1) / MR * MR;
        float* ap = nullptr;
        if (a.pack) {
          ap = buffers.a_data(size_t(kc * mc_padded));
          (*a.pack)(ic, mc, pc, kc, ap);
        }
        for (int64_t jr = 0; jr < nc; jr += NR) {
          const float* b_panel = bp + (jr / NR) * kc * NR;
          for (int64_t ir = 0; ir < mc; ir += MR) {
            float* c_tile = c + (ic + ir) * ldc + jc + jr;
            const int64_t rows = std::min(MR, mc - ir), cols = std::min(NR, nc - jr);
            if (fused && ic == m_begin && ir == 0 && cols == NR) {
              micro_kernel_t<false, true>(kc, ap, nullptr, nullptr, b_panel, c_tile, ldc, alpha, block_beta, rows, cols, nullptr,
                                          BRows{source->b + pc * source->ldb + jc + jr, source->ldb});
            } else if (a.pack) {
              micro_kernel(kc, ap + (ir / MR) * kc * MR, b_panel, c_tile, ldc, alpha, block_beta, rows, cols);
            } else {
              const float* a_rows[MR];
              for (int64_t r = 0; r < MR; ++r) a_rows[r] = in_place_row(a.in_place, ic + ir + r, m);
              float* c_rows[MR];
              if (a.in_place.c_row_offsets)
                for (int64_t r = 0; r < rows; ++r) c_rows[r] = c + a.in_place.c_row_offsets[ic + ir + r] + jc + jr;
              micro_kernel_t<true>(kc, nullptr, a_rows, a.in_place.offsets + pc, b_panel, c_tile, ldc, alpha, block_beta, rows, cols,
                                   a.in_place.c_row_offsets ? c_rows : nullptr);
            }
          }
        }
      }
    }
  }
}

}  // namespace

bool sgemm_kernel_available() {
  static const bool available = [] {
    const char* env = std::getenv("PNP_GEMM");
    if (env && std::string(env) == "eigen") return false;
    return cpu_has_avx512();
  }();
  return available;
}

namespace {

void run_driver(int64_t m, int64_t n, int64_t k, float alpha, const GemmA& pack_a, const GemmPackB& pack_b, float beta, float* c,
                int64_t ldc, const GemmBSource* source = nullptr) {
  if (m <= 0 || n <= 0) return;
  const double flops = 2.0 * double(m) * double(n) * double(k);
  const int threads = flops < 2e6 ? 1 : omp_get_max_threads();
  // With A in place, a B that is one block (every convolution's weights) is packed once here for
  // all chunks instead of once per chunk.
  // The buffer is the calling thread's and kept (fresh pages are slow); the chunks only read it.
  const float* packed_b = nullptr;
  if (!pack_a.pack && n <= NC && k <= block_k_of(pack_a) && threads > 1) {
    thread_local std::vector<float> shared_b;
    const int64_t panels = (n + NR - 1) / NR;
    if (shared_b.size() < size_t(panels * k * NR + 16)) shared_b.resize(size_t(panels * k * NR + 16));
    float* dst = PackBuffers::align(shared_b.data());
#pragma omp parallel for num_threads(threads)
    for (int64_t j = 0; j < panels; ++j) pack_b(0, k, j * NR, std::min(NR, n - j * NR), dst + j * k * NR);
    packed_b = dst;
  }
  if (threads <= 1) {
    driver_range(0, m, m, 0, n, k, alpha, pack_a, pack_b, packed_b, beta, c, ldc, source);
    return;
  }
  // Split the larger side into chunks of whole micro-tiles, handed out dynamically so a thread
  // slowed down by the host does not hold the other one at the barrier. A chunk re-packs the
  // other operand, so chunks stay wide enough (>= 512 columns or rows) for that to be cheap.
  const bool split_n = n >= m;
  const int64_t extent = split_n ? n : m, unit = split_n ? NR : MR;
  const int64_t tiles = (extent + unit - 1) / unit;
  // A multiple of the thread count, so an even split never leaves one thread a chunk behind.
  const int64_t min_tiles = std::max<int64_t>(1, 512 / unit);
  const int64_t per_thread = std::clamp<int64_t>(tiles / (threads * min_tiles), 1, 8);
  const int64_t chunks = std::min<int64_t>(tiles, threads * per_thread);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int64_t chunk = 0; chunk < chunks; ++chunk) {
    const int64_t begin = std::min(extent, tiles * chunk / chunks * unit);
    const int64_t end = std::min(extent, tiles * (chunk + 1) / chunks * unit);
    if (begin >= end) continue;
    if (split_n)
      driver_range(0, m, m, begin, end, k, alpha, pack_a, pack_b, packed_b ? packed_b + begin * k : nullptr, beta, c, ldc, source);
    else
      driver_range(begin, end, m, 0, n, k, alpha, pack_a, pack_b, packed_b, beta, c, ldc, source);
  }
}

}  // namespace

void sgemm_driver(int64_t m, int64_t n, int64_t k, float alpha, const GemmPackA& pack_a, const GemmPackB& pack_b, float beta, float* c,
                  int64_t ldc) {
  run_driver(m, n, k, alpha, GemmA{&pack_a, {}}, pack_b, beta, c, ldc);
}

void sgemm_driver(int64_t m, int64_t n, int64_t k, float alpha, const GemmAInPlace& a, const GemmPackB& pack_b, float beta, float* c,
                  int64_t ldc) {
  run_driver(m, n, k, alpha, GemmA{nullptr, a}, pack_b, beta, c, ldc);
}

void sgemm_in_place_packed_b(int64_t m, int64_t n, int64_t k, const GemmAInPlace& a, const float* packed_b, float beta, float* c,
                             int64_t ldc) {
  PNP_CHECK(!a.c_row_offsets && a.block_k == 0 && k <= KC_IN_PLACE, "sgemm_in_place_packed_b: C row offsets and K blocks are ",
            "sgemm_driver's; this product sums k = ", k, " (at most ", KC_IN_PLACE, ") in one block into rows ldc apart");
  for (int64_t jr = 0; jr < n; jr += NR) {
    const float* panel = packed_b + (jr / NR) * k * NR;
    for (int64_t ir = 0; ir < m; ir += MR) {
      const float* a_rows[MR];
      for (int64_t r = 0; r < MR; ++r) a_rows[r] = in_place_row(a, ir + r, m);
      micro_kernel_t<true>(k, nullptr, a_rows, a.offsets, panel, c + ir * ldc + jr, ldc, 1.0f, beta, std::min(MR, m - ir),
                           std::min(NR, n - jr));
    }
  }
}

__attribute__((target("avx2"))) void transpose_8x8(const float* src, int64_t ld, float* dst, int64_t ld_dst, const float* add) {
  __m256 r0 = _mm256_loadu_ps(src), r1 = _mm256_loadu_ps(src + ld), r2 = _mm256_loadu_ps(src + 2 * ld), r3 = _mm256_loadu_ps(src + 3 * ld),
         r4 = _mm256_loadu_ps(src + 4 * ld), r5 = _mm256_loadu_ps(src + 5 * ld), r6 = _mm256_loadu_ps(src + 6 * ld),
         r7 = _mm256_loadu_ps(src + 7 * ld);
  const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpackhi_ps(r0, r1), t2 = _mm256_unpacklo_ps(r2, r3),
               t3 = _mm256_unpackhi_ps(r2, r3), t4 = _mm256_unpacklo_ps(r4, r5), t5 = _mm256_unpackhi_ps(r4, r5),
               t6 = _mm256_unpacklo_ps(r6, r7), t7 = _mm256_unpackhi_ps(r6, r7);
  const __m256 u0 = _mm256_shuffle_ps(t0, t2, 0x44), u1 = _mm256_shuffle_ps(t0, t2, 0xEE), u2 = _mm256_shuffle_ps(t1, t3, 0x44),
               u3 = _mm256_shuffle_ps(t1, t3, 0xEE), u4 = _mm256_shuffle_ps(t4, t6, 0x44), u5 = _mm256_shuffle_ps(t4, t6, 0xEE),
               u6 = _mm256_shuffle_ps(t5, t7, 0x44), u7 = _mm256_shuffle_ps(t5, t7, 0xEE);
  __m256 out[8] = {_mm256_permute2f128_ps(u0, u4, 0x20), _mm256_permute2f128_ps(u1, u5, 0x20), _mm256_permute2f128_ps(u2, u6, 0x20),
                   _mm256_permute2f128_ps(u3, u7, 0x20), _mm256_permute2f128_ps(u0, u4, 0x31), _mm256_permute2f128_ps(u1, u5, 0x31),
                   _mm256_permute2f128_ps(u2, u6, 0x31), _mm256_permute2f128_ps(u3, u7, 0x31)};
  for (int j = 0; j < 8; ++j) {
    if (add) out[j] = _mm256_add_ps(out[j], _mm256_set1_ps(add[j]));
    _mm256_storeu_ps(dst + j * ld_dst, out[j]);
  }
}

void gemm_pack_a_rowmajor(const float* a, int64_t lda, bool trans, int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) {
  static_assert(MR == 8, "the transposing packer assumes 8-row micro-panels");
  for (int64_t i = 0; i < mc; i += MR) {
    const int64_t rows = std::min(MR, mc - i);
    if (trans) {  // A^T[m, k] = A[k, m]: each k gives MR contiguous values
      for (int64_t p = 0; p < kc; ++p) {
        const float* src = a + (k0 + p) * lda + m0 + i;
        int64_t r = 0;
        for (; r < rows; ++r) dst[r] = src[r];
        for (; r < MR; ++r) dst[r] = 0.0f;
        dst += MR;
      }
    } else {
      int64_t p = 0;
      if (rows == MR)  // full panels: 8 x 8 blocks transposed in registers
        for (; p + 8 <= kc; p += 8) {
          transpose_8x8(a + (m0 + i) * lda + k0 + p, lda, dst, MR, nullptr);
          dst += 8 * MR;
        }
      for (; p < kc; ++p) {
        int64_t r = 0;
        for (; r < rows; ++r) dst[r] = a[(m0 + i + r) * lda + k0 + p];
        for (; r < MR; ++r) dst[r] = 0.0f;
        dst += MR;
      }
    }
  }
}

namespace {

// Packs kc rows of 32 contiguous values (src rows ld apart) into dst (64-byte aligned): two
// vector copies a row instead of a memcpy call.
__attribute__((target("avx512f"))) void pack_rows_of_32(const float* src, int64_t ld, int64_t kc, float* dst) {
  for (int64_t p = 0; p < kc; ++p, src += ld, dst += 32) {
    _mm512_store_ps(dst, _mm512_loadu_ps(src));
    _mm512_store_ps(dst + 16, _mm512_loadu_ps(src + 16));
  }
}

}  // namespace

void gemm_pack_b_rowmajor(const float* b, int64_t ldb, bool trans, int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
  static_assert(NR == 32, "pack_rows_of_32 packs 32-wide panels");
  for (int64_t j = 0; j < nc; j += NR) {
    const int64_t cols = std::min(NR, nc - j);
    if (!trans && cols == NR && (reinterpret_cast<uintptr_t>(dst) & 63) == 0 && sgemm_kernel_available()) {
      pack_rows_of_32(b + k0 * ldb + n0 + j, ldb, kc, dst);
      dst += kc * NR;
      continue;
    }
    if (!trans) {  // B[k, n]: each k gives NR contiguous values
      for (int64_t p = 0; p < kc; ++p) {
        const float* src = b + (k0 + p) * ldb + n0 + j;
        std::memcpy(dst, src, size_t(cols) * sizeof(float));
        for (int64_t q = cols; q < NR; ++q) dst[q] = 0.0f;
        dst += NR;
      }
    } else {  // B^T[k, n] = B[n, k]
      int64_t p = 0;
      if (cols == NR && sgemm_kernel_available())  // full panels: 8 x 8 blocks transposed in registers
        for (; p + 8 <= kc; p += 8) {
          for (int64_t q = 0; q < NR; q += 8) transpose_8x8(b + (n0 + j + q) * ldb + k0 + p, ldb, dst + q, NR, nullptr);
          dst += 8 * NR;
        }
      for (; p < kc; ++p) {
        int64_t q = 0;
        for (; q < cols; ++q) dst[q] = b[(n0 + j + q) * ldb + k0 + p];
        for (; q < NR; ++q) dst[q] = 0.0f;
        dst += NR;
      }
    }
  }
}

void sgemm_packed(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda, const float* b,
                  int64_t ldb, float beta, float* c, int64_t ldc) {
  const GemmPackA pack_a = [=](int64_t m0, int64_t mc, int64_t k0, int64_t kc, float* dst) {
    gemm_pack_a_rowmajor(a, lda, trans_a, m0, mc, k0, kc, dst);
  };
  const GemmPackB pack_b = [=](int64_t k0, int64_t kc, int64_t n0, int64_t nc, float* dst) {
    gemm_pack_b_rowmajor(b, ldb, trans_b, k0, kc, n0, nc, dst);
  };
  const GemmBSource source{b, ldb};
  run_driver(m, n, k, alpha, GemmA{&pack_a, {}}, pack_b, beta, c, ldc, trans_b ? nullptr : &source);
}

}  // namespace pnp
