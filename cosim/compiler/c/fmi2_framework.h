/* Shared FMI 2.0 Co-Simulation framework of mnekf-cosim.
 *
 * A generated model file (model.c) defines, before including fmi2_framework.c:
 *   MODEL_IDENTIFIER_STRING, MODEL_GUID, N_REALS, N_STATES, VR_INTERNAL_STEP,
 *   STATE_VRS[], DERIVATIVE_VRS[]   value references of the states and their derivatives,
 *   VARIABLES[N_REALS]              name, kind and range of every real variable,
 *   model_start_values(r)           start values of parameters, states and inputs,
 *   model_calculated_parameters(r)  parameters bound to expressions of other parameters,
 *   model_evaluate(r, time)         all derivatives and algebraic variables from the
 *                                   states, inputs and parameters in r.
 * All model variables live in one array r[] indexed by value reference.
 *
 * A discrete-time model (a sampled estimator) defines MODEL_DISCRETE, N_STATES 0 and
 *   VR_SAMPLE_TIME                  the value reference of its fixed sampling time,
 *   model_initialize(r, msg, size)  its internal state from its parameters at the end of
 *                                   initialisation; 0 and a message when they are invalid,
 *   model_step(r, t, msg, size)     one sample: the inputs held over [t, t + Ts) in, the
 *                                   outputs of that sample out; 0 and a message on failure.
 * fmi2DoStep then accepts only steps of the sampling time. Its internal state lives in r[]
 * beyond the published variables, so FMU state get/set/serialise covers it.
 */
#ifndef MNEKF_FMI2_FRAMEWORK_H
#define MNEKF_FMI2_FRAMEWORK_H

#include <math.h> /* the generated equations call pow, fmin, fmax ... */

typedef enum {
    KIND_TUNABLE_PARAMETER,
    KIND_FIXED_PARAMETER,
    KIND_CALCULATED_PARAMETER,
    KIND_STATE,
    KIND_DERIVATIVE,
    KIND_INPUT,
    KIND_OUTPUT,
    KIND_LOCAL
} fmu_kind_t;

typedef struct {
    const char *name;
    fmu_kind_t kind;
    int has_min;
    double min;
    int has_max;
    double max;
} fmu_variable_t;

#endif
