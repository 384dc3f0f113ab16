/* Streaming kernel of JerkPlanner.nodes: out[r, :] = x[r, :] @ M.
 *
 * x is (R, K), M is (K, C), out is (R, C), all C-contiguous float64, with K the number
 * of basis solutions, 4 to 6 (positions and velocities at both ends, then the fixed
 * start and end accelerations). Rows r0 <= r < r1 are written, so callers can split the
 * rows across threads. A batch's output is far larger than the caches and is not read
 * back here, so whole cache lines are written with non-temporal (streaming) stores:
 * they skip the read-for-ownership that ordinary stores pay for each line, which halves
 * the memory traffic. x86-64 with AVX2 and FMA, or AVX-512 (about 15 % faster, the same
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
#define JK_INLINE static inline __attribute__((always_inline))

/* one element in the order and rounding of the vector loop (fused multiply-adds) */
__attribute__((target("avx2,fma")))
JK_INLINE double jk_one_fma(const double *x, const int K, const double *M, int64_t C,
                            int64_t j) {
    double s = x[0] * M[j];
    s = __builtin_fma(x[1], M[C + j], s);
    s = __builtin_fma(x[2], M[2 * C + j], s);
    s = __builtin_fma(x[3], M[3 * C + j], s);
    if (K > 4) s = __builtin_fma(x[4], M[4 * C + j], s);
    if (K > 5) s = __builtin_fma(x[5], M[5 * C + j], s);
    return s;
}

/* One kernel per instruction set, from one text: VEC is the vector type, W its width
 * in doubles and P the intrinsics' prefix (_mm256, _mm512). Every element goes through
 * the same multiply and fused multiply-adds whatever W is, so the two kernels give the
 * same bits. K is a constant wherever the helpers are inlined (jk_rows_ISA switches on
 * it), so the loops carry no test of K and K = 4 runs the code it always ran.
 *
 * jk_compute_ISA: columns j0 <= j < j1 of one row into dst[0 .. j1 - j0).
 * jk_stream_ISA: src[0 .. len) to dst, whole cache lines with streaming stores and
 *   ordinary stores only for the partial lines at the two ends.
 * jk_rows_body_ISA: short rows are computed a block at a time into scratch that stays
 *   in L1, and each block, contiguous in the output, is streamed out as one flat range;
 *   long rows go a piece at a time. So the lines are whole however short a row is or
 *   wherever it starts. */
#define JK_KERNEL(ISA, TARGET, VEC, W, P)                                               \
    __attribute__((target(TARGET)))                                                     \
    JK_INLINE void jk_compute_##ISA(const double *xr, const int K, const double *M,     \
                                    int64_t C, int64_t j0, int64_t j1, double *dst) {   \
        const VEC x0 = P##_set1_pd(xr[0]), x1 = P##_set1_pd(xr[1]);                     \
        const VEC x2 = P##_set1_pd(xr[2]), x3 = P##_set1_pd(xr[3]);                     \
        const VEC x4 = P##_set1_pd(K > 4 ? xr[4] : 0.0);                                \
        const VEC x5 = P##_set1_pd(K > 5 ? xr[5] : 0.0);                                \
        int64_t j = j0;                                                                 \
        for (; j + W <= j1; j += W) {                                                   \
            VEC a = P##_mul_pd(x0, P##_loadu_pd(M + j));                                \
            a = P##_fmadd_pd(x1, P##_loadu_pd(M + C + j), a);                           \
            a = P##_fmadd_pd(x2, P##_loadu_pd(M + 2 * C + j), a);                       \
            a = P##_fmadd_pd(x3, P##_loadu_pd(M + 3 * C + j), a);                       \
            if (K > 4) a = P##_fmadd_pd(x4, P##_loadu_pd(M + 4 * C + j), a);            \
            if (K > 5) a = P##_fmadd_pd(x5, P##_loadu_pd(M + 5 * C + j), a);            \
            P##_storeu_pd(dst + (j - j0), a);                                           \
        }                                                                               \
        for (; j < j1; ++j) dst[j - j0] = jk_one_fma(xr, K, M, C, j);                   \
    }                                                                                   \
                                                                                        \
    __attribute__((target(TARGET)))                                                     \
    static inline void jk_stream_##ISA(double *dst, const double *src, int64_t len) {   \
        int64_t k = 0;                                                                  \
        for (; k < len && ((uintptr_t)(dst + k) & 63u); ++k) dst[k] = src[k];           \
        for (; k + 8 <= len; k += 8)                                                    \
            for (int w = 0; w < 8; w += W)                                              \
                P##_stream_pd(dst + k + w, P##_loadu_pd(src + k + w));                  \
        for (; k < len; ++k) dst[k] = src[k];                                           \
    }                                                                                   \
                                                                                        \
    __attribute__((target(TARGET)))                                                     \
    JK_INLINE void jk_rows_body_##ISA(const double *x, const int K, const double *M,    \
                                      int64_t C, double *out, int64_t r0, int64_t r1) { \
        double scratch[JK_BLOCK] __attribute__((aligned(64)));                          \
        if (C > JK_BLOCK) {                                                             \
            for (int64_t r = r0; r < r1; ++r) {                                         \
                for (int64_t j0 = 0; j0 < C; j0 += JK_BLOCK) {                          \
                    int64_t j1 = j0 + JK_BLOCK < C ? j0 + JK_BLOCK : C;                 \
                    jk_compute_##ISA(x + K * r, K, M, C, j0, j1, scratch);              \
                    jk_stream_##ISA(out + r * C + j0, scratch, j1 - j0);                \
                }                                                                       \
            }                                                                           \
        } else {                                                                        \
            const int64_t per = JK_BLOCK / C;                                           \
            for (int64_t rb = r0; rb < r1; rb += per) {                                 \
                int64_t re = rb + per < r1 ? rb + per : r1;                             \
                for (int64_t r = rb; r < re; ++r)                                       \
                    jk_compute_##ISA(x + K * r, K, M, C, 0, C, scratch + (r - rb) * C); \
                jk_stream_##ISA(out + rb * C, scratch, (re - rb) * C);                  \
            }                                                                           \
        }                                                                               \
        _mm_sfence(); /* streaming stores are visible to every thread after this */     \
    }                                                                                   \
                                                                                        \
    /* 0 when done, -1 for a K it was not built for (nothing written) */                \
    __attribute__((target(TARGET)))                                                     \
    int jk_rows_##ISA(const double *x, int64_t K, const double *M, int64_t C,           \
                      double *out, int64_t r0, int64_t r1) {                            \
        switch (K) {                                                                    \
        case 4: jk_rows_body_##ISA(x, 4, M, C, out, r0, r1); return 0;                  \
        case 5: jk_rows_body_##ISA(x, 5, M, C, out, r0, r1); return 0;                  \
        case 6: jk_rows_body_##ISA(x, 6, M, C, out, r0, r1); return 0;                  \
        default: return -1;                                                             \
        }                                                                               \
    }

JK_KERNEL(avx2, "avx2,fma", __m256d, 4, _mm256)
JK_KERNEL(avx512, "avx512f,avx2,fma", __m512d, 8, _mm512)
#endif

/* What this CPU runs: 2 for AVX-512 (jk_rows_avx512), 1 for AVX2 and FMA
 * (jk_rows_avx2), 0 for neither: callers then keep to numpy, whose GEMM is the
 * better portable loop. */
int jk_streaming_available(void) {
#ifdef JK_X86
    if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return 0;
    return __builtin_cpu_supports("avx512f") ? 2 : 1;
#else
    return 0;
#endif
}
