/* Streaming kernel of JerkPlanner.nodes: out[r, :] = x[r, :] @ M (+ off[r % m, :]).
 *
 * x is (R, 4), M is (4, C), off is (m, C) or NULL, out is (R, C), all C-contiguous
 * float64. Rows r0 <= r < r1 are written, so callers can split the rows across
 * threads. A batch's output is far larger than the caches and is not read back here,
 * so whole cache lines are written with non-temporal (streaming) stores: they skip
 * the read-for-ownership that ordinary stores pay for each line, which halves the
 * memory traffic. x86-64 with AVX2 and FMA, or AVX-512 (about 15 % faster, the same
 * bits), only (jk_streaming_available): elsewhere the library keeps to numpy.
 */
#include <stddef.h>
#include <stdint.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define JK_X86 1
#endif

#ifdef JK_X86
#define JK_BLOCK 1024 /* doubles of scratch: 8 KiB, in L1 */

/* one element in the order and rounding of the vector loop (fused multiply-adds) */
__attribute__((target("avx2,fma")))
static inline double jk_one_fma(const double *x, const double *M, int64_t C, int64_t j,
                                const double *o) {
    double s = x[0] * M[j];
    s = __builtin_fma(x[1], M[C + j], s);
    s = __builtin_fma(x[2], M[2 * C + j], s);
    s = __builtin_fma(x[3], M[3 * C + j], s);
    return o ? s + o[j] : s;
}

/* columns j0 <= j < j1 of one row into dst[0 .. j1 - j0) */
__attribute__((target("avx2,fma")))
static inline void jk_compute(const double *xr, const double *M, int64_t C, const double *o,
                              int64_t j0, int64_t j1, double *dst) {
    const __m256d x0 = _mm256_set1_pd(xr[0]), x1 = _mm256_set1_pd(xr[1]);
    const __m256d x2 = _mm256_set1_pd(xr[2]), x3 = _mm256_set1_pd(xr[3]);
    int64_t j = j0;
    for (; j + 4 <= j1; j += 4) {
        __m256d a = _mm256_mul_pd(x0, _mm256_loadu_pd(M + j));
        a = _mm256_fmadd_pd(x1, _mm256_loadu_pd(M + C + j), a);
        a = _mm256_fmadd_pd(x2, _mm256_loadu_pd(M + 2 * C + j), a);
        a = _mm256_fmadd_pd(x3, _mm256_loadu_pd(M + 3 * C + j), a);
        if (o) a = _mm256_add_pd(a, _mm256_loadu_pd(o + j));
        _mm256_storeu_pd(dst + (j - j0), a);
    }
    for (; j < j1; ++j) dst[j - j0] = jk_one_fma(xr, M, C, j, o);
}

/* src[0 .. len) to dst: whole cache lines with streaming stores, ordinary stores only
 * for the partial lines at the two ends */
__attribute__((target("avx2,fma")))
static inline void jk_stream(double *dst, const double *src, int64_t len) {
    int64_t k = 0;
    for (; k < len && ((uintptr_t)(dst + k) & 63u); ++k) dst[k] = src[k];
    for (; k + 8 <= len; k += 8) {
        _mm256_stream_pd(dst + k, _mm256_loadu_pd(src + k));
        _mm256_stream_pd(dst + k + 4, _mm256_loadu_pd(src + k + 4));
    }
    for (; k < len; ++k) dst[k] = src[k];
}

/* The same element order and rounding with 8-wide vectors and one full cache line per
 * streaming store: bitwise the same results as the AVX2 path. */
__attribute__((target("avx512f")))
static inline void jk_compute512(const double *xr, const double *M, int64_t C,
                                 const double *o, int64_t j0, int64_t j1, double *dst) {
    const __m512d x0 = _mm512_set1_pd(xr[0]), x1 = _mm512_set1_pd(xr[1]);
    const __m512d x2 = _mm512_set1_pd(xr[2]), x3 = _mm512_set1_pd(xr[3]);
    int64_t j = j0;
    for (; j + 8 <= j1; j += 8) {
        __m512d a = _mm512_mul_pd(x0, _mm512_loadu_pd(M + j));
        a = _mm512_fmadd_pd(x1, _mm512_loadu_pd(M + C + j), a);
        a = _mm512_fmadd_pd(x2, _mm512_loadu_pd(M + 2 * C + j), a);
        a = _mm512_fmadd_pd(x3, _mm512_loadu_pd(M + 3 * C + j), a);
        if (o) a = _mm512_add_pd(a, _mm512_loadu_pd(o + j));
        _mm512_storeu_pd(dst + (j - j0), a);
    }
    for (; j < j1; ++j) dst[j - j0] = jk_one_fma(xr, M, C, j, o);
}

__attribute__((target("avx512f")))
static inline void jk_stream512(double *dst, const double *src, int64_t len) {
    int64_t k = 0;
    for (; k < len && ((uintptr_t)(dst + k) & 63u); ++k) dst[k] = src[k];
    for (; k + 8 <= len; k += 8) _mm512_stream_pd(dst + k, _mm512_loadu_pd(src + k));
    for (; k < len; ++k) dst[k] = src[k];
}

/* Short rows are computed a block at a time into scratch that stays in L1, and each
 * block, contiguous in the output, is streamed out as one flat range; long rows go a
 * piece at a time. So the lines are whole however short a row is or wherever it
 * starts, and every element is computed the same way wherever it lands. */
#define JK_ROWS(NAME, TARGET, COMPUTE, STREAM)                                          \
    __attribute__((target(TARGET)))                                                     \
    void NAME(const double *x, const double *M, int64_t C, const double *off, int64_t m, \
              double *out, int64_t r0, int64_t r1) {                                    \
        double scratch[JK_BLOCK] __attribute__((aligned(64)));                          \
        if (C > JK_BLOCK) {                                                             \
            for (int64_t r = r0; r < r1; ++r) {                                         \
                const double *o = off ? off + (r % m) * C : NULL;                       \
                for (int64_t j0 = 0; j0 < C; j0 += JK_BLOCK) {                          \
                    int64_t j1 = j0 + JK_BLOCK < C ? j0 + JK_BLOCK : C;                 \
                    COMPUTE(x + 4 * r, M, C, o, j0, j1, scratch);                       \
                    STREAM(out + r * C + j0, scratch, j1 - j0);                         \
                }                                                                       \
            }                                                                           \
        } else {                                                                        \
            const int64_t per = JK_BLOCK / C;                                           \
            for (int64_t rb = r0; rb < r1; rb += per) {                                 \
                int64_t re = rb + per < r1 ? rb + per : r1;                             \
                for (int64_t r = rb; r < re; ++r)                                       \
                    COMPUTE(x + 4 * r, M, C, off ? off + (r % m) * C : NULL, 0, C,      \
                            scratch + (r - rb) * C);                                    \
                STREAM(out + rb * C, scratch, (re - rb) * C);                           \
            }                                                                           \
        }                                                                               \
        _mm_sfence(); /* streaming stores are visible to every thread after this */     \
    }

JK_ROWS(jk_affine_rows_avx2, "avx2,fma", jk_compute, jk_stream)
JK_ROWS(jk_affine_rows_avx512, "avx512f,avx2,fma", jk_compute512, jk_stream512)
#endif

/* What this CPU runs: 2 for AVX-512 (jk_affine_rows_avx512), 1 for AVX2 and FMA
 * (jk_affine_rows_avx2), 0 for neither: callers then keep to numpy, whose GEMM is the
 * better portable loop. */
int jk_streaming_available(void) {
#ifdef JK_X86
    if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return 0;
    return __builtin_cpu_supports("avx512f") ? 2 : 1;
#else
    return 0;
#endif
}
