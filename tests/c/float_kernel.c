/* The kernel in its number type (double, or float with -DMNEKF_FLOAT), stepped on a recorded
 * log: the template's MNEKF (three members at 6.5, 2 and 0.5 T2N, the default Q, P0 and R of
 * estimators.FilterConfig for a speed noise of 1e-3 pu, the exact zero-order hold, the second
 * layer of Eq. 11-13 with gamma 1e5 and beta 10 1/s), without change detection.
 *
 *   cc -std=c99 -O2 -ffp-contract=off [-DMNEKF_FLOAT] -Iestimators/native tests/c/float_kernel.c \
 *      estimators/native/kernel.c -lm -o float_kernel && ./float_kernel < me_w1.txt
 *
 * Reads "me w1" per line (per unit), prints the fused T2 of every sample (%.9g), or
 * "diverged at K: REASON" and exits 1. tests/test_number_type.py compiles it both ways. */
#include <math.h>
#include <stdio.h>

#include "kernel.h"

#define N 3  /* members */
#define NS 5 /* states */
#define T2N 0.203

static mnekf_real x[N * NS], P[N * NS * NS], x0[N * NS], innovation[N], Sv[N], K[N * NS], F[N * NS * NS], scores[N];
static mnekf_real block[NS + 1 + (3 * NS + 3) * N];

int main(void)
{
    const mnekf_real q[NS] = {1e-8, 1e-8, 1e-4, 1e-3, 1e-7}, p0[NS] = {1.0, 1.0, 1.0, 0.01, 25.0};
    const mnekf_real initial[N] = {6.5 * T2N, 2.0 * T2N, 0.5 * T2N};
    /* Eq. 11, exact for a held error, in the kernel's number type */
    const mnekf_real decay = mnekf_exp(-10 * MNEKF_LITERAL(0.005)), gain = MNEKF_LITERAL(1e5) * (1 - decay) / 10;
    mnekf_filter f = {.states = NS, .T1 = 0.203, .Tc = 0.0026, .Ts = 0.005, .R = 1e-6, .lo = 0.05, .hi = 50.0,
                      .discretisation = MNEKF_ZOH, .substeps = 1};
    mnekf_layer l = {.decay = decay, .gain = gain, .floor = 1e-12, .posterior = 1};
    mnekf_record record = {block, block + NS, block + NS + 1, block + NS + 1 + NS * N, block + NS + 1 + 2 * NS * N,
                           block + NS + 1 + (2 * NS + 1) * N, block + NS + 1 + (2 * NS + 2) * N};
    mnekf_estimator e = {.filter = &f, .layer = &l, .runs = 1, .members = N,
                         .bank = {.filters = N, .states = NS, .x = x, .P = P, .x0 = x0, .innovation = innovation,
                                  .S = Sv, .K = K, .F = F, .scores = scores}};
    for (int i = 0; i < NS; i++) {
        f.Q[(NS + 1) * i] = q[i];
        f.P0[(NS + 1) * i] = p0[i];
    }
    for (int j = 0; j < N; j++) {
        x0[NS * j + 4] = x[NS * j + 4] = 1 / initial[j];
        for (int i = 0; i < NS * NS; i++) P[NS * NS * j + i] = f.P0[i];
    }
    e.found_at = -1;
    double me, w1;
    while (scanf("%lf %lf", &me, &w1) == 2) {
        const mnekf_real u = (mnekf_real)me, y = (mnekf_real)w1;
        const int status = mnekf_sample(&e, &u, &y, &record);
        if (status != MNEKF_OK) {
            printf("diverged at %ld: %d\n", e.sample, status);
            return 1;
        }
        printf("%.9g\n", (double)record.T2[0]);
    }
    return 0;
}
