/* The embedded export on a recorded input, bare-metal under QEMU. input.h (generated) holds
 * N_SAMPLES pairs ME[k], W1[k] in the export's number type.
 *
 * Without BENCH: each sample's columns (mnekf_embedded_read) as the hexadecimal bits of each
 * value, one line a sample, for a comparison with the host build of the same precision.
 * With BENCH: each step between the calls mnekf_bench_begin and mnekf_bench_end, where the
 * instruction-counting plugin (tests/benchmarks/qemu_insn.c) reads its counter, after an empty
 * pair (the markers' own cost); the stack the steps used (painted before them); no output per
 * sample. */
#include <stdint.h>
#include <string.h>

#include "input.h"
#include "mnekf_embedded.h"
#include "semihost.h"

__attribute__((noinline)) void mnekf_bench_begin(void) { __asm volatile("" ::: "memory"); }
__attribute__((noinline)) void mnekf_bench_end(void) { __asm volatile("" ::: "memory"); }


static char *put_decimal(char *out, unsigned long value)
{
    char digits[12];
    int n = 0;
    do digits[n++] = (char)('0' + value % 10); while (value /= 10);
    while (n) *out++ = digits[--n];
    return out;
}

static void fail(long sample, int status, int member)
{
    char line[64], *at = line;
    memcpy(at, "diverged ", 9);
    at = put_decimal(at + 9, (unsigned long)sample);
    *at++ = ' ';
    at = put_decimal(at, (unsigned long)status);
    *at++ = ' ';
    at = put_decimal(at, (unsigned long)(member + 1));
    *at++ = '\n';
    *at = 0;
    semihost_write0(line);
}

#ifdef BENCH
extern uint32_t __stack_limit;
#define PAINT 0x5AA55AA5u

int main(void)
{
    volatile uint32_t here = 0;
    uint32_t *bottom = &__stack_limit, *top = (uint32_t *)((uintptr_t)&here & ~(uintptr_t)7) - 16;
    int failed;
    for (uint32_t *p = bottom; p < top; p++) *p = PAINT; /* below this frame, less a margin */
    mnekf_embedded_init();
    mnekf_bench_begin();
    mnekf_bench_end();
    for (long k = 0; k < N_SAMPLES; k++) {
        mnekf_bench_begin();
        const int status = mnekf_embedded_step(ME[k], W1[k], &failed);
        mnekf_bench_end();
        if (status != MNEKF_OK) return fail(k, status, failed), 1;
    }
    uint32_t *p = bottom;
    while (p < top && *p == PAINT) p++;
    char line[48], *at = line;
    memcpy(at, "stack ", 6);
    at = put_decimal(at + 6, (unsigned long)((uintptr_t)top - (uintptr_t)p));
    *at++ = '\n';
    *at = 0;
    semihost_write0(line);
    return 0;
}
#else
static char *put_hex(char *out, uint64_t value, int digits)
{
    for (int i = digits - 1; i >= 0; i--) *out++ = "0123456789abcdef"[(value >> (4 * i)) & 0xF];
    return out;
}

int main(void)
{
    static char line[MNEKF_EMBEDDED_COLUMNS * 17 + 2];
    mnekf_real columns[MNEKF_EMBEDDED_COLUMNS];
    int failed;
    mnekf_embedded_init();
    for (long k = 0; k < N_SAMPLES; k++) {
        const int status = mnekf_embedded_step(ME[k], W1[k], &failed);
        if (status != MNEKF_OK) return fail(k, status, failed), 1;
        mnekf_embedded_read(columns);
        char *at = line;
        for (int j = 0; j < MNEKF_EMBEDDED_COLUMNS; j++) {
#ifdef MNEKF_FLOAT
            uint32_t bits;
#else
            uint64_t bits;
#endif
            memcpy(&bits, &columns[j], sizeof bits);
            at = put_hex(at, bits, 2 * (int)sizeof bits);
            *at++ = j + 1 < MNEKF_EMBEDDED_COLUMNS ? ' ' : '\n';
        }
        *at = 0;
        semihost_write0(line);
    }
    return 0;
}
#endif
