/* The embedded export on a long recording, for tests/findings/embedded.py: reads the samples as
 * binary doubles (me, w1 pairs) from standard input, steps the export in its number type, and
 * writes each sample's fused T2 as a binary double to standard output. A divergence ends it
 * with the sample, the member and the reason on standard error, and status 1. */
#include <stdio.h>

#include "mnekf_embedded.h"

int main(void)
{
    double pair[2], T2;
    mnekf_real columns[MNEKF_EMBEDDED_COLUMNS];
    long sample = 0;
    int failed;
    mnekf_embedded_init();
    while (fread(pair, sizeof pair[0], 2, stdin) == 2) {
        const int status = mnekf_embedded_step((mnekf_real)pair[0], (mnekf_real)pair[1], &failed);
        if (status != MNEKF_OK) {
            fprintf(stderr, "%ld %d %s\n", sample, failed + 1,
                    status == MNEKF_NOT_FINITE ? "not-finite" : "not-positive-definite");
            return 1;
        }
        mnekf_embedded_read(columns);
        T2 = (double)columns[MNEKF_EMBEDDED_T2];
        fwrite(&T2, sizeof T2, 1, stdout);
        sample++;
    }
    return 0;
}
