/* stats: percentiles of int64 samples (nanoseconds) for the benchmarks. Header-only.
 *
 *     bench_sort_i64(v, n);
 *     double p99 = bench_pct_i64(v, n, 0.99); // the sample at rank ceil(0.99 n)
 */
#ifndef HIL_PERF_STATS_H
#define HIL_PERF_STATS_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

static inline int bench_cmp_i64_(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return x < y ? -1 : x > y;
}

static inline void bench_sort_i64(int64_t *v, size_t n)
{
    qsort(v, n, sizeof *v, bench_cmp_i64_);
}

/* The q-quantile of the sorted v[0..n): the sample at rank ceil(q n). */
static inline double bench_pct_i64(const int64_t *v, size_t n, double q)
{
    size_t i = (size_t)ceil(q * (double)n);
    return (double)v[i ? i - 1 : 0];
}

#endif
