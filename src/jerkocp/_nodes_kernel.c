/* Streaming kernel of JerkPlanner.nodes: out[r, :] = x[r, :] @ M (+ off[r % m, :]).
 *
 * x is (R, 4), M is (4, C), off is (m, C) or NULL, out is (R, C), all C-contiguous
 * float64. Rows r0 <= r < r1 are written, so callers can split the rows across
 * threads. A batch's output is far larger than the caches and is not read back here,
 * so whole cache lines are written with non-temporal (streaming) stores: they skip
 * the read-for-ownership that ordinary stores pay for each line, which halves the
 * memory traffic. The few elements of a row outside whole lines use ordinary stores.
 * jk_affine_rows returns 2 for the AVX2/FMA path, 1 for the portable loop (also
 * exported as jk_rows_portable, so that it is tested on machines that take the other).
 */
#include <stddef.h>
#include <stdint.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define JK_X86 1
#endif

static inline double jk_one(const double *x, const double *M, int64_t C, int64_t j,
                            const double *o) {
    double s = x[0] * M[j] + x[1] * M[C + j] + x[2] * M[2 * C + j] + x[3] * M[3 * C + j];
    return o ? s + o[j] : s;
}

#ifdef JK_X86
/* one element in the order and rounding of the vector loop (fused multiply-adds), so
 * that a value never depends on where the row lies relative to a cache line */
__attribute__((target("avx2,fma")))
static inline double jk_one_fma(const double *x, const double *M, int64_t C, int64_t j,
                                const double *o) {
    double s = x[0] * M[j];
    s = __builtin_fma(x[1], M[C + j], s);
    s = __builtin_fma(x[2], M[2 * C + j], s);
    s = __builtin_fma(x[3], M[3 * C + j], s);
    return o ? s + o[j] : s;
}

__attribute__((target("avx2,fma")))
static void jk_rows_avx2(const double *x, const double *M, int64_t C, const double *off,
                         int64_t m, double *out, int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
        const double *xr = x + 4 * r;
        const double *o = off ? off + (r % m) * C : NULL;
        double *dst = out + r * C;
        const __m256d x0 = _mm256_set1_pd(xr[0]), x1 = _mm256_set1_pd(xr[1]);
        const __m256d x2 = _mm256_set1_pd(xr[2]), x3 = _mm256_set1_pd(xr[3]);
        int64_t j = 0;
        for (; j < C && ((uintptr_t)(dst + j) & 63u); ++j)  /* up to a cache line */
            dst[j] = jk_one_fma(xr, M, C, j, o);
        for (; j + 8 <= C; j += 8) {                         /* whole lines */
            __m256d a = _mm256_mul_pd(x0, _mm256_loadu_pd(M + j));
            __m256d b = _mm256_mul_pd(x0, _mm256_loadu_pd(M + j + 4));
            a = _mm256_fmadd_pd(x1, _mm256_loadu_pd(M + C + j), a);
            b = _mm256_fmadd_pd(x1, _mm256_loadu_pd(M + C + j + 4), b);
            a = _mm256_fmadd_pd(x2, _mm256_loadu_pd(M + 2 * C + j), a);
            b = _mm256_fmadd_pd(x2, _mm256_loadu_pd(M + 2 * C + j + 4), b);
            a = _mm256_fmadd_pd(x3, _mm256_loadu_pd(M + 3 * C + j), a);
            b = _mm256_fmadd_pd(x3, _mm256_loadu_pd(M + 3 * C + j + 4), b);
            if (o) {
                a = _mm256_add_pd(a, _mm256_loadu_pd(o + j));
                b = _mm256_add_pd(b, _mm256_loadu_pd(o + j + 4));
            }
            _mm256_stream_pd(dst + j, a);
            _mm256_stream_pd(dst + j + 4, b);
        }
        for (; j < C; ++j)                                   /* the rest of the row */
            dst[j] = jk_one_fma(xr, M, C, j, o);
    }
    _mm_sfence();  /* streaming stores are visible to every thread after this */
}
#endif

void jk_rows_portable(const double *x, const double *M, int64_t C, const double *off,
                             int64_t m, double *out, int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
        const double *xr = x + 4 * r;
        const double *o = off ? off + (r % m) * C : NULL;
        double *dst = out + r * C;
        for (int64_t j = 0; j < C; ++j) dst[j] = jk_one(xr, M, C, j, o);
    }
}

int jk_affine_rows(const double *x, const double *M, int64_t C, const double *off,
                   int64_t m, double *out, int64_t r0, int64_t r1) {
#ifdef JK_X86
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
        jk_rows_avx2(x, M, C, off, m, out, r0, r1);
        return 2;
    }
#endif
    jk_rows_portable(x, M, C, off, m, out, r0, r1);
    return 1;
}
