/* The native kernel looped without Python: the C limit the bindings are measured against.
 *
 *   cc -O3 -std=c99 -ffp-contract=off -Iestimators/native tests/benchmarks/bench_kernel.c \
 *      estimators/native/kernel.c -lm -o bench_kernel && ./bench_kernel
 *
 * (tests/benchmarks/bench_estimators.py compiles and runs it.) Prints one line per
 * discretisation and n: the median over 5 repeats of microseconds per mnekf_sample, after
 * a warm-up, on a synthetic input. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "kernel.h"

#define STEPS 20000
#define REPEATS 5

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int compare(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double run(int discretisation, int n)
{
    mnekf_filter f = {.states = 5, .T1 = 0.203, .Tc = 0.0026, .Ts = 0.005, .R = 4e-6, .lo = 0.05, .hi = 50.0,
                      .discretisation = discretisation, .substeps = 10};
    const double q[5] = {1e-6, 1e-6, 1e-4, 1e-3, 1e-5};
    for (int i = 0; i < 5; i++) { f.Q[6 * i] = q[i]; f.P0[6 * i] = 1.0; }
    mnekf_layer l = {.decay = exp(-10.0 * 0.005), .gain = 1e5 * (1 - exp(-10.0 * 0.005)) / 10.0, .floor = 1e-12,
                     .posterior = 1};
    double *x = calloc(5 * n, sizeof *x), *P = calloc(25 * n, sizeof *P), *scores = calloc(n, sizeof *scores);
    double *innovation = calloc(n, sizeof *innovation), *S = calloc(n, sizeof *S), *x0 = calloc(5 * n, sizeof *x0);
    double *K = calloc(5 * n, sizeof *K), *F = calloc(25 * n, sizeof *F);
    double *block = calloc(6 + 13 * n, sizeof *block);
    mnekf_record record = {block, block + 5, block + 6, block + 6 + 5 * n, block + 6 + 10 * n, block + 6 + 11 * n,
                           block + 6 + 12 * n};
    mnekf_estimator e = {.filter = &f, .layer = &l, .runs = 1, .members = n,
                         .bank = {.filters = n, .states = 5, .x = x, .P = P, .x0 = x0, .innovation = innovation,
                                  .S = S, .K = K, .F = F, .scores = scores}};
    double samples[REPEATS];
    for (int repeat = -1; repeat < REPEATS; repeat++) { /* repeat -1 is the warm-up */
        for (int i = 0; i < n; i++) {
            x0[5 * i + 4] = 1.0 / (0.1 + 1.2 * i / (n > 1 ? n - 1 : 1));
            memset(x + 5 * i, 0, 5 * sizeof *x);
            x[5 * i + 4] = x0[5 * i + 4];
            memcpy(P + 25 * i, f.P0, 25 * sizeof *P);
            scores[i] = 0.0;
        }
        e.sample = 0;
        double speed = 0.0;
        const double start = now();
        for (int k = 0; k < STEPS; k++) {
            const double u = ((k / 200) % 2) ? -1.0 : 1.0;
            speed += 0.005 * (u - 0.5 * speed);
            if (mnekf_sample(&e, &u, &speed, &record)) {
                fprintf(stderr, "diverged at %d\n", k);
                exit(1);
            }
        }
        if (repeat >= 0) samples[repeat] = (now() - start) / STEPS * 1e6;
    }
    qsort(samples, REPEATS, sizeof *samples, compare);
    free(x); free(P); free(scores); free(innovation); free(S); free(x0); free(K); free(F); free(block);
    return samples[REPEATS / 2];
}

int main(void)
{
    const char *names[] = {"euler", "substeps", "zoh"};
    const int sizes[] = {1, 3, 6, 12};
    for (int d = 0; d < 3; d++)
        for (int s = 0; s < 4; s++)
            printf("%s %d %.4f\n", names[d], sizes[s], run(d, sizes[s]));
    return 0;
}
