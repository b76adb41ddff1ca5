/* Rows of doubles as CSV text, byte for byte what Python's "%.17g" % value writes.

   "%.17g" is the value correctly rounded to 17 significant digits (ties to even), printed
   in fixed notation for decimal exponents -4 <= E < 17 and in exponent notation otherwise,
   trailing zeros dropped. The C library's printf does this exactly but takes about 360 ns a
   value; an hour of test 4 is 26 million values. For |x| in [1e-6, 1e15) the rounding is
   done here exactly in 128-bit integers: x = m 2^-k with m < 2^53, so x 10^s (s = 16 - E
   <= 22) is the integer N = m 10^s (< 2^127) over 2^k, and the 17 digits are N / 2^k
   rounded to nearest, ties to even, from the remainder. Every other value (subnormal,
   tiny, huge) goes to snprintf, which rounds the same way, and so does every value where
   the compiler has no 128-bit integers (MSVC). */
#include "rows.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#if defined(__SIZEOF_INT128__)
__extension__ typedef unsigned __int128 u128; /* GCC and Clang on 64-bit targets */

static const uint64_t TEN16 = 10000000000000000ULL, TEN17 = 100000000000000000ULL;

#define TEN19 ((u128)10000000000000000000ULL)
static const u128 TENS[23] = { /* 10^0 ... 10^22 */
    1ULL, 10ULL, 100ULL, 1000ULL,
    10000ULL, 100000ULL, 1000000ULL, 10000000ULL,
    100000000ULL, 1000000000ULL, 10000000000ULL, 100000000000ULL,
    1000000000000ULL, 10000000000000ULL, 100000000000000ULL, 1000000000000000ULL,
    10000000000000000ULL, 100000000000000000ULL, 1000000000000000000ULL, 10000000000000000000ULL,
    TEN19 * 10, TEN19 * 100, TEN19 * 1000};

/* The 17 digits of |x| and its decimal exponent E; 0 when x is outside the exact range. */
static int seventeen_digits(double x, uint64_t *digits, int *exponent) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    int biased = (int)((bits >> 52) & 0x7ff);
    uint64_t m = (bits & ((1ULL << 52) - 1)) | (1ULL << 52);
    int k = 1075 - biased; /* |x| = m 2^-k */
    /* x in [2^b, 2^(b+1)): E is floor(b log10 2) or one more, which the loop below finds */
    int E = (int)floor((biased - 1023) * 0.30102999566398120);
    for (int tries = 0; tries < 3; tries++) {
        if (E < -6 || E > 14) return 0;
        u128 N = (u128)m * TENS[16 - E];
        u128 q = N >> k;
        if (q < TEN16) { E--; continue; }
        if (q >= TEN17) { E++; continue; }
        u128 rest = N & (((u128)1 << k) - 1), half = (u128)1 << (k - 1);
        if (rest > half || (rest == half && (q & 1))) q++;
        if (q == TEN17) { q = TEN16; E++; }
        *digits = (uint64_t)q;
        *exponent = E;
        return 1;
    }
    return 0;
}

#else
static int seventeen_digits(double x, uint64_t *digits, int *exponent) {
    (void)x; (void)digits; (void)exponent;
    return 0;
}
#endif

static const char PAIRS[] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                            "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                            "8081828384858687888990919293949596979899";

static char *format_value(double x, char *p) {
    if (isnan(x)) return p;
    if (x == 0) {
        if (signbit(x)) *p++ = '-';
        *p++ = '0';
        return p;
    }
    double size = fabs(x);
    uint64_t q;
    int E;
    if (!(size >= 1e-6 && size < 1e15) || !seventeen_digits(x, &q, &E))
        return p + snprintf(p, CSV_VALUE_BYTES, "%.17g", x); /* inf too: "inf", "-inf" */
    char d[18];
    for (int i = 16; i > 0; i -= 2) { memcpy(d + i - 1, PAIRS + 2 * (q % 100), 2); q /= 100; }
    d[0] = (char)('0' + q); /* 17 digits: eight pairs from the right, then the first */
    int n = 17;
    while (n > 1 && d[n - 1] == '0') n--;
    if (signbit(x)) *p++ = '-';
    if (E < -4) { /* exponent notation, at least two exponent digits */
        *p++ = d[0];
        if (n > 1) { *p++ = '.'; memcpy(p, d + 1, n - 1); p += n - 1; }
        int e = -E;
        *p++ = 'e'; *p++ = '-';
        if (e >= 100) *p++ = (char)('0' + e / 100);
        *p++ = (char)('0' + e / 10 % 10); *p++ = (char)('0' + e % 10);
    } else if (E < 0) { /* 0.000ddd */
        *p++ = '0'; *p++ = '.';
        for (int i = 0; i < -E - 1; i++) *p++ = '0';
        memcpy(p, d, n); p += n;
    } else { /* E + 1 integer digits, then the rest without trailing zeros */
        memcpy(p, d, E + 1); p += E + 1;
        if (n > E + 1) { *p++ = '.'; memcpy(p, d + E + 1, n - E - 1); p += n - E - 1; }
    }
    return p;
}

size_t csv_format_rows(const double *values, size_t rows, size_t cols, char *out) {
    char *p = out;
    for (size_t i = 0; i < rows; i++) {
        for (size_t j = 0; j < cols; j++) {
            if (j) *p++ = ',';
            p = format_value(values[i * cols + j], p);
        }
        *p++ = '\n';
    }
    return (size_t)(p - out);
}
