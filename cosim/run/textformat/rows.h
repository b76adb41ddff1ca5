/* Rows of doubles as CSV text, each value as C's and Python's "%.17g" (see rows.c). */
#include <stddef.h>

/* The most bytes one value takes ("-2.2250738585072014e-308") plus its separator. */
#define CSV_VALUE_BYTES 25

/* Writes `rows` rows of `cols` doubles (row-major) into `out` as comma-separated lines, each
   ending in '\n'; a NaN is an empty field. `out` holds at least rows * cols * CSV_VALUE_BYTES
   + 32 bytes. Returns the number of bytes written. */
size_t csv_format_rows(const double *values, size_t rows, size_t cols, char *out);
