/* The divider's throughput on this machine, the bound of a step whose bars each take one
 * exactly rounded square root and two divisions (README, "Benchmarks"; docs/performance.md).
 *
 *     gcc -O2 -mavx2 bench/divider.c -o /tmp/divider && /tmp/divider
 *
 * Twelve independent chains of 4-lane vsqrtpd (each followed by a multiplication, so that
 * the values stay away from 1) and of 4-lane vdivpd: more chains than the units' latency
 * needs, so the loop runs at their throughput. Prints nanoseconds per instruction and the
 * bound in bar-steps per second per core: 4 bars per (1 square root + 2 divisions). */
#include <immintrin.h>
#include <stdio.h>
#include <time.h>

#define CHAINS 12
#define ROUNDS 20000000L

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static double sink(__m256d *a) {
    double s = 0, o[4];
    for (int k = 0; k < CHAINS; k++) {
        _mm256_storeu_pd(o, a[k]);
        s += o[0];
    }
    return s;
}

int main(void) {
    __m256d a[CHAINS];
    const __m256d c = _mm256_set1_pd(1.9), d = _mm256_set1_pd(1.0000001);
    for (int k = 0; k < CHAINS; k++) a[k] = _mm256_set1_pd(1.5 + k);
    double t0 = now();
    for (long i = 0; i < ROUNDS; i++)
        for (int k = 0; k < CHAINS; k++) a[k] = _mm256_mul_pd(_mm256_sqrt_pd(a[k]), c);
    double ts = (now() - t0) / (ROUNDS * (double)CHAINS);
    double s1 = sink(a);
    for (int k = 0; k < CHAINS; k++) a[k] = _mm256_set1_pd(1.5 + k);
    t0 = now();
    for (long i = 0; i < ROUNDS; i++)
        for (int k = 0; k < CHAINS; k++) a[k] = _mm256_div_pd(a[k], d);
    double td = (now() - t0) / (ROUNDS * (double)CHAINS);
    double s2 = sink(a);
    double per_bar = (ts + 2 * td) / 4;
    printf("vsqrtpd ymm: %.3f ns, vdivpd ymm: %.3f ns, a bar: %.3f ns, bound: %.0f M bar-steps/s per core (%g)\n",
           ts * 1e9, td * 1e9, per_bar * 1e9, 1e-6 / per_bar, s1 + s2);
    return 0;
}
