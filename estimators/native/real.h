/* The kernel's number type and the maths it needs: double by default (the Python extension,
 * whose arrays are float64, and the estimator FMU), float where MNEKF_FLOAT is defined (a
 * controller with a single-precision FPU). One name per function, for both: C99's <tgmath.h>
 * would do it, but newlib's needs complex functions it does not have. */
#ifndef MNEKF_REAL_H
#define MNEKF_REAL_H

#include <math.h>

/* MNEKF_LITERAL(0.25): a floating literal of the number type (the kernel's literals are
 * otherwise integers, or rationals of integers divided in the number type: no double literal
 * makes a float expression double, with any compiler and without -fsingle-precision-constant). */
#ifdef MNEKF_FLOAT
#define MNEKF_LITERAL(x) x##f
typedef float mnekf_real;
#define mnekf_sqrt sqrtf
#define mnekf_sin sinf
#define mnekf_cos cosf
#define mnekf_exp expf
#define mnekf_log logf
#define mnekf_fabs fabsf
#else
#define MNEKF_LITERAL(x) x
typedef double mnekf_real;
#define mnekf_sqrt sqrt
#define mnekf_sin sin
#define mnekf_cos cos
#define mnekf_exp exp
#define mnekf_log log
#define mnekf_fabs fabs
#endif

#endif
