/* Shared FMI 2.0 Co-Simulation framework of mnekf-cosim; see fmi2_framework.h.
 *
 * Included once, after the generated model.c, by the FMU's single translation unit all.c.
 * The model is integrated with the classical fixed-step Runge-Kutta method of order 4;
 * each communication step h is split into ceil(h / internalStepSize) equal sub-steps, the
 * inputs held constant over the step (zero-order hold, as set by the master).
 *
 * A refused call (wrong mode, bad argument, parameter out of its Modelica min/max range)
 * returns fmi2Error, logs why and leaves the instance as it was. A failure of the
 * integration (a state that is no longer finite) puts the instance in the error mode, from
 * which only fmi2Reset, fmi2SetFMUstate and fmi2FreeInstance lead out.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INITIALIZATION = 2,
    MODE_STEP_COMPLETE = 4,
    MODE_TERMINATED = 8,
    MODE_ERROR = 16,
    MODE_EVENT = 32,      /* Model Exchange */
    MODE_CONTINUOUS = 64  /* Model Exchange: continuous-time mode */
} fmu_mode_t;

/* A model file built for one interface defines MODEL_HAS_CS and/or MODEL_HAS_ME; without
   either it is a Co-Simulation FMU, as before the Model Exchange interface existed. */
#if !defined(MODEL_HAS_CS) && !defined(MODEL_HAS_ME)
#define MODEL_HAS_CS
#endif
#define MODE_RUNNING (MODE_STEP_COMPLETE | MODE_EVENT | MODE_CONTINUOUS)

#define STATE_MAGIC 0x4D4E454Bu /* "MNEK" */
/* One fmi2DoStep integrates at most this many RK4 steps (250 s at the default 0.25 ms, about
 * a tenth of a second of work): a mistaken huge step is refused instead of running for
 * minutes inside one call, where the importer cannot interrupt it. */
#define MAX_INTERNAL_STEPS 1000000L

typedef struct {
    unsigned int magic;
    unsigned int n_reals;
    fmu_mode_t mode;
    int stop_time_defined;
    double stop_time;
    double time;
    double r[N_REALS];
} fmu_snapshot_t;

typedef struct {
    fmu_snapshot_t s;
    fmi2Type type;
    int outputs_valid;
    int logging_on;
    unsigned log_categories; /* LOG_* bits enabled by fmi2SetDebugLogging */
    char *instance_name;
    fmi2ComponentEnvironment environment;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    double x0[N_STATES > 0 ? N_STATES : 1];
    double k[4][N_STATES > 0 ? N_STATES : 1];
    double backup[N_REALS];
} fmu_instance_t;

static const char *mode_name(fmu_mode_t mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INITIALIZATION: return "initialization";
    case MODE_STEP_COMPLETE: return "step complete";
    case MODE_TERMINATED: return "terminated";
    case MODE_EVENT: return "event";
    case MODE_CONTINUOUS: return "continuous time";
    default: return "error";
    }
}

#define LOG_ERROR 1u
#define LOG_WARNING 2u
#define LOG_ALL 4u

static unsigned category_bit(const char *category)
{
    if (strcmp(category, "logStatusError") == 0) return LOG_ERROR;
    if (strcmp(category, "logStatusWarning") == 0) return LOG_WARNING;
    if (strcmp(category, "logAll") == 0) return LOG_ALL;
    return 0;
}

/* Errors are always logged; other messages when debug logging is on for their category. */
static void log_message(fmu_instance_t *c, fmi2Status status, const char *category,
                        const char *format, ...)
{
    char text[512], escaped[1024];
    size_t i, j;
    va_list args;
    if (c == NULL || c->logger == NULL) return;
    if (status < fmi2Error && !(c->logging_on && (c->log_categories & (category_bit(category) | LOG_ALL))))
        return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* The logger's message is a printf format (FMI 2.0): every '%' of the text (a GUID or
       an instance name given by the importer, say) is doubled, so that importers that
       format it and those that pass it on as it is (Python loggers without a proxy) both
       show the text and none reads variadic arguments that are not there. */
    for (i = 0, j = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    c->logger(c->environment, c->instance_name, status, category, escaped);
}

#define FAIL(c, ...)                                                                  \
    do {                                                                              \
        log_message((c), fmi2Error, "logStatusError", __VA_ARGS__);                   \
        return fmi2Error;                                                             \
    } while (0)

static int check_mode(fmu_instance_t *c, const char *function, int allowed)
{
    if (c == NULL) return 0;
    if (c->s.mode & allowed) return 1;
    log_message(c, fmi2Error, "logStatusError", "%s is not allowed in mode '%s'", function,
                mode_name(c->s.mode));
    return 0;
}

static void evaluate(fmu_instance_t *c)
{
    model_evaluate(c->s.r, c->s.time);
    c->outputs_valid = 1;
}

static int check_range(fmu_instance_t *c, unsigned int vr, double value)
{
    const fmu_variable_t *v = &VARIABLES[vr];
    if (!isfinite(value)) {
        log_message(c, fmi2Error, "logStatusError", "%s: value %g is not finite", v->name, value);
        return 0;
    }
    if (v->has_min && value < v->min) {
        log_message(c, fmi2Error, "logStatusError", "%s: value %g is below its minimum %g",
                    v->name, value, v->min);
        return 0;
    }
    if (v->has_max && value > v->max) {
        log_message(c, fmi2Error, "logStatusError", "%s: value %g is above its maximum %g",
                    v->name, value, v->max);
        return 0;
    }
    return 1;
}

static int parameters_valid(fmu_instance_t *c)
{
    unsigned int vr;
    for (vr = 0; vr < N_REALS; vr++) {
        fmu_kind_t kind = VARIABLES[vr].kind;
        if ((kind == KIND_TUNABLE_PARAMETER || kind == KIND_FIXED_PARAMETER ||
             kind == KIND_CALCULATED_PARAMETER) && !check_range(c, vr, c->s.r[vr]))
            return 0;
    }
    return 1;
}

static void set_start_values(fmu_instance_t *c)
{
    memset(c->s.r, 0, sizeof c->s.r);
    model_start_values(c->s.r);
    model_calculated_parameters(c->s.r);
    c->s.time = 0.0;
    c->s.stop_time_defined = 0;
    c->s.stop_time = 0.0;
    c->s.mode = MODE_INSTANTIATED;
    c->outputs_valid = 0;
}

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                               size_t nCategories, const fmi2String categories[])
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    unsigned enabled = 0;
    if (c == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL)
        FAIL(c, "fmi2SetDebugLogging: %u categories announced, but the category array is NULL",
             (unsigned)nCategories);
    for (i = 0; i < nCategories; i++) {
        unsigned bit = categories[i] ? category_bit(categories[i]) : 0;
        if (bit == 0)
            FAIL(c, "fmi2SetDebugLogging: unknown log category '%s'",
                 categories[i] ? categories[i] : "(null)");
        enabled |= bit;
    }
    c->logging_on = loggingOn ? 1 : 0;
    c->log_categories = nCategories > 0 ? enabled : (LOG_ERROR | LOG_WARNING | LOG_ALL);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    fmu_instance_t *c;
    fmi2CallbackAllocateMemory allocate = calloc;
    fmi2CallbackFreeMemory release = free;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions != NULL && functions->allocateMemory != NULL && functions->freeMemory != NULL) {
        allocate = functions->allocateMemory;
        release = functions->freeMemory;
    }
    c = (fmu_instance_t *)allocate(1, sizeof(fmu_instance_t));
    if (c == NULL) return NULL;
    c->allocate = allocate;
    c->release = release;
    c->logger = functions ? functions->logger : NULL;
    c->environment = functions ? functions->componentEnvironment : NULL;
    c->logging_on = loggingOn ? 1 : 0;
    c->log_categories = LOG_ERROR | LOG_WARNING | LOG_ALL;
    if (instanceName == NULL) instanceName = "";
    c->instance_name = (char *)allocate(strlen(instanceName) + 1, 1);
    if (c->instance_name == NULL) {
        release(c);
        return NULL;
    }
    strcpy(c->instance_name, instanceName);
    {
        int supported = 0;
#ifdef MODEL_HAS_CS
        supported |= fmuType == fmi2CoSimulation;
#endif
#if defined(MODEL_HAS_ME) && !defined(MODEL_DISCRETE)
        supported |= fmuType == fmi2ModelExchange;
#endif
        if (!supported) {
            log_message(c, fmi2Error, "logStatusError", "fmi2Instantiate: this FMU does not support %s",
                        fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
            release(c->instance_name);
            release(c);
            return NULL;
        }
    }
    c->type = fmuType;
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(c, fmi2Error, "logStatusError",
                    "fmi2Instantiate: GUID '%s' does not match the FMU's '%s'",
                    fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        release(c->instance_name);
        release(c);
        return NULL;
    }
    c->s.magic = STATE_MAGIC;
    c->s.n_reals = N_REALS;
    set_start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    fmi2CallbackFreeMemory release;
    if (c == NULL) return;
    release = c->release;
    release(c->instance_name);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    (void)toleranceDefined;
    (void)tolerance;
    if (!check_mode(c, "fmi2SetupExperiment", MODE_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) FAIL(c, "fmi2SetupExperiment: start time is not finite");
    if (stopTimeDefined && !(stopTime >= startTime))
        FAIL(c, "fmi2SetupExperiment: stop time %g is before the start time %g", stopTime,
             startTime);
    c->s.time = startTime;
    c->s.stop_time_defined = stopTimeDefined ? 1 : 0;
    c->s.stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2EnterInitializationMode", MODE_INSTANTIATED)) return fmi2Error;
    model_calculated_parameters(c->s.r);
    if (!parameters_valid(c)) return fmi2Error;
    c->s.mode = MODE_INITIALIZATION;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2ExitInitializationMode", MODE_INITIALIZATION)) return fmi2Error;
#ifdef MODEL_DISCRETE
    {
        char message[256] = "";
        if (!model_initialize(c->s.r, message, sizeof message))
            FAIL(c, "fmi2ExitInitializationMode: %s", message);
    }
#endif
    evaluate(c);
    c->s.mode = c->type == fmi2ModelExchange ? MODE_EVENT : MODE_STEP_COMPLETE;
    log_message(c, fmi2OK, "logAll", "initialised at t = %g s", c->s.time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2Terminate", MODE_RUNNING)) return fmi2Error;
    c->s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL) return fmi2Error;
    set_start_values(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- getters and setters */

static int valid_references(fmu_instance_t *c, const char *function, const fmi2ValueReference vr[],
                            size_t nvr, unsigned int limit)
{
    size_t i;
    if (nvr > 0 && vr == NULL) {
        log_message(c, fmi2Error, "logStatusError", "%s: value reference array is NULL", function);
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= limit) {
            log_message(c, fmi2Error, "logStatusError", "%s: unknown value reference %u", function,
                        (unsigned int)vr[i]);
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    /* FMI 2.0: not before initialisation mode, when the values are not yet consistent */
    if (!check_mode(c, "fmi2GetReal", MODE_INITIALIZATION | MODE_RUNNING | MODE_TERMINATED | MODE_ERROR))
        return fmi2Error;
    if (!valid_references(c, "fmi2GetReal", vr, nvr, N_REALS)) return fmi2Error;
    if (nvr > 0 && value == NULL) FAIL(c, "fmi2GetReal: value array is NULL");
    if (!c->outputs_valid && c->s.mode != MODE_ERROR) {
        if (c->s.mode & (MODE_INSTANTIATED | MODE_INITIALIZATION))
            model_calculated_parameters(c->s.r);
        evaluate(c);
    }
    for (i = 0; i < nvr; i++) value[i] = c->s.r[vr[i]];
    return fmi2OK;
}

static int settable(fmu_kind_t kind, fmu_mode_t mode)
{
    switch (kind) {
    case KIND_TUNABLE_PARAMETER:
        /* Model Exchange: a tunable parameter changes at an event only */
        return (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE | MODE_EVENT)) != 0;
    case KIND_INPUT:
        return (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_RUNNING)) != 0;
    case KIND_FIXED_PARAMETER:
    case KIND_STATE:
        return (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION)) != 0;
    default:
        return 0;
    }
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    int parameters_changed = 0;
    if (!check_mode(c, "fmi2SetReal", MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_RUNNING))
        return fmi2Error;
    if (!valid_references(c, "fmi2SetReal", vr, nvr, N_REALS)) return fmi2Error;
    if (nvr > 0 && value == NULL) FAIL(c, "fmi2SetReal: value array is NULL");
    for (i = 0; i < nvr; i++) {
        const fmu_variable_t *v = &VARIABLES[vr[i]];
        if (!settable(v->kind, c->s.mode))
            FAIL(c, "fmi2SetReal: %s cannot be set in mode '%s'", v->name, mode_name(c->s.mode));
        if (!check_range(c, vr[i], value[i])) return fmi2Error;
        if (v->kind == KIND_TUNABLE_PARAMETER || v->kind == KIND_FIXED_PARAMETER)
            parameters_changed = 1;
    }
    if (parameters_changed) memcpy(c->backup, c->s.r, sizeof c->backup);
    for (i = 0; i < nvr; i++) c->s.r[vr[i]] = value[i];
    if (parameters_changed) {
        model_calculated_parameters(c->s.r);
        if (!parameters_valid(c)) {
            memcpy(c->s.r, c->backup, sizeof c->backup);
            return fmi2Error;
        }
    }
    c->outputs_valid = 0;
    return fmi2OK;
}

#define NO_VARIABLES_OF_TYPE(function, type, qualifier)                                      \
    fmi2Status function(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,  \
                        qualifier type value[])                                              \
    {                                                                                        \
        fmu_instance_t *c = (fmu_instance_t *)component;                                     \
        (void)value;                                                                         \
        if (c == NULL) return fmi2Error;                                                     \
        if (!valid_references(c, #function, vr, nvr, 0)) return fmi2Error;                   \
        return fmi2OK;                                                                       \
    }

NO_VARIABLES_OF_TYPE(fmi2GetInteger, fmi2Integer, )
NO_VARIABLES_OF_TYPE(fmi2GetBoolean, fmi2Boolean, )
NO_VARIABLES_OF_TYPE(fmi2GetString, fmi2String, )
NO_VARIABLES_OF_TYPE(fmi2SetInteger, fmi2Integer, const)
NO_VARIABLES_OF_TYPE(fmi2SetBoolean, fmi2Boolean, const)
NO_VARIABLES_OF_TYPE(fmi2SetString, fmi2String, const)

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    fmu_snapshot_t *snapshot;
    if (c == NULL || state == NULL) return fmi2Error;
    snapshot = (fmu_snapshot_t *)*state;
    if (snapshot == NULL) {
        snapshot = (fmu_snapshot_t *)c->allocate(1, sizeof(fmu_snapshot_t));
        if (snapshot == NULL) FAIL(c, "fmi2GetFMUstate: out of memory");
    }
    *snapshot = c->s;
    *state = snapshot;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    const fmu_snapshot_t *snapshot = (const fmu_snapshot_t *)state;
    if (c == NULL) return fmi2Error;
    if (snapshot == NULL || snapshot->magic != STATE_MAGIC || snapshot->n_reals != N_REALS)
        FAIL(c, "fmi2SetFMUstate: not a state of this FMU");
    c->s = *snapshot;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL || state == NULL) return fmi2Error;
    if (*state != NULL) c->release(*state);
    *state = NULL;
    return fmi2OK;
}

/* A serialized state is the snapshot and its FNV-1a checksum: a state corrupted in storage
 * or in transit is refused, not loaded into the instance. */
#define STATE_BYTES (sizeof(fmu_snapshot_t) + sizeof(unsigned long long))

static unsigned long long checksum(const fmi2Byte *bytes, size_t n)
{
    unsigned long long hash = 1469598103934665603ull;
    size_t i;
    for (i = 0; i < n; i++) {
        hash ^= (unsigned char)bytes[i];
        hash *= 1099511628211ull;
    }
    return hash;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size)
{
    (void)state;
    if (component == NULL || size == NULL) return fmi2Error;
    *size = STATE_BYTES;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state,
                                 fmi2Byte serializedState[], size_t size)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL || state == NULL || serializedState == NULL) return fmi2Error;
    if (size < STATE_BYTES)
        FAIL(c, "fmi2SerializeFMUstate: buffer of %u bytes is smaller than %u", (unsigned)size,
             (unsigned)STATE_BYTES);
    memcpy(serializedState, state, sizeof(fmu_snapshot_t));
    {
        const unsigned long long sum = checksum(serializedState, sizeof(fmu_snapshot_t));
        memcpy(serializedState + sizeof(fmu_snapshot_t), &sum, sizeof sum);
    }
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    fmu_snapshot_t snapshot;
    if (c == NULL || serializedState == NULL || state == NULL) return fmi2Error;
    if (size != STATE_BYTES)
        FAIL(c, "fmi2DeSerializeFMUstate: %u bytes given, a state of this FMU has %u",
             (unsigned)size, (unsigned)STATE_BYTES);
    {
        unsigned long long sum;
        memcpy(&sum, serializedState + sizeof(fmu_snapshot_t), sizeof sum);
        if (sum != checksum(serializedState, sizeof(fmu_snapshot_t)))
            FAIL(c, "fmi2DeSerializeFMUstate: the state is corrupted (its checksum does not match)");
    }
    memcpy(&snapshot, serializedState, sizeof snapshot);
    if (snapshot.magic != STATE_MAGIC || snapshot.n_reals != N_REALS)
        FAIL(c, "fmi2DeSerializeFMUstate: not a state of this FMU");
    if (*state == NULL) {
        *state = c->allocate(1, sizeof(fmu_snapshot_t));
        if (*state == NULL) FAIL(c, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(*state, &snapshot, sizeof snapshot);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                        const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    FAIL((fmu_instance_t *)component, "fmi2GetDirectionalDerivative is not provided");
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL((fmu_instance_t *)component, "fmi2SetRealInputDerivatives: inputs are held constant");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL((fmu_instance_t *)component, "fmi2GetRealOutputDerivatives is not provided");
}

static void derivatives(fmu_instance_t *c, double time, double *out)
{
    int i;
    model_evaluate(c->s.r, time);
    for (i = 0; i < N_STATES; i++) out[i] = c->s.r[DERIVATIVE_VRS[i]];
}

static void rk4_step(fmu_instance_t *c, double t, double h)
{
    int i;
    double *r = c->s.r;
    for (i = 0; i < N_STATES; i++) c->x0[i] = r[STATE_VRS[i]];
    derivatives(c, t, c->k[0]);
    for (i = 0; i < N_STATES; i++) r[STATE_VRS[i]] = c->x0[i] + 0.5 * h * c->k[0][i];
    derivatives(c, t + 0.5 * h, c->k[1]);
    for (i = 0; i < N_STATES; i++) r[STATE_VRS[i]] = c->x0[i] + 0.5 * h * c->k[1][i];
    derivatives(c, t + 0.5 * h, c->k[2]);
    for (i = 0; i < N_STATES; i++) r[STATE_VRS[i]] = c->x0[i] + h * c->k[2][i];
    derivatives(c, t + h, c->k[3]);
    for (i = 0; i < N_STATES; i++)
        r[STATE_VRS[i]] = c->x0[i] + h / 6.0 * (c->k[0][i] + 2.0 * c->k[1][i] +
                                               2.0 * c->k[2][i] + c->k[3][i]);
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    double h = communicationStepSize;
    double tolerance;
    long n, k;
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!check_mode(c, "fmi2DoStep", MODE_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h))
        FAIL(c, "fmi2DoStep: communication step size %g must be positive and finite", h);
    tolerance = 1e-9 * (fabs(c->s.time) > 1.0 ? fabs(c->s.time) : 1.0);
    /* written as "not within" so that a NaN communication point is refused too */
    if (!(fabs(currentCommunicationPoint - c->s.time) <= tolerance))
        FAIL(c, "fmi2DoStep: communication point %.17g differs from the FMU time %.17g",
             currentCommunicationPoint, c->s.time);
    if (c->s.stop_time_defined && currentCommunicationPoint + h > c->s.stop_time + tolerance)
        FAIL(c, "fmi2DoStep: step to %g goes past the stop time %g", currentCommunicationPoint + h,
             c->s.stop_time);
#ifdef MODEL_DISCRETE
    {
        const double Ts = c->s.r[VR_SAMPLE_TIME];
        char message[256] = "";
        (void)n, (void)k, (void)i;
        if (fabs(h - Ts) > 1e-9 * Ts)
            FAIL(c, "fmi2DoStep: communication step %g s differs from the sampling time Ts = %g s; "
                    "this FMU steps one sample at a time", h, Ts);
        if (!model_step(c->s.r, currentCommunicationPoint, message, sizeof message)) {
            c->s.mode = MODE_ERROR;
            FAIL(c, "fmi2DoStep: %s", message);
        }
        c->s.time = currentCommunicationPoint + h;
        c->outputs_valid = 1;
        return fmi2OK;
    }
#endif
    if (h / c->s.r[VR_INTERNAL_STEP] > MAX_INTERNAL_STEPS)
        FAIL(c, "fmi2DoStep: a step of %g s is more than %g internal steps of %g s; step at most %g s at a time",
             h, (double)MAX_INTERNAL_STEPS, c->s.r[VR_INTERNAL_STEP], MAX_INTERNAL_STEPS * c->s.r[VR_INTERNAL_STEP]);
    n = (long)ceil(h / c->s.r[VR_INTERNAL_STEP] - 1e-9);
    if (n < 1) n = 1;
    for (k = 0; k < n; k++) rk4_step(c, currentCommunicationPoint + k * (h / n), h / n);
    c->s.time = currentCommunicationPoint + h;
    evaluate(c);
    for (i = 0; i < N_STATES; i++) {
        if (!isfinite(c->s.r[STATE_VRS[i]])) {
            c->s.mode = MODE_ERROR;
            FAIL(c, "fmi2DoStep: %s is no longer finite at t = %g", VARIABLES[STATE_VRS[i]].name,
                 c->s.time);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    FAIL((fmu_instance_t *)component, "fmi2CancelStep: steps are never asynchronous");
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL || value == NULL) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = c->s.mode == MODE_ERROR ? fmi2Error : fmi2OK;
        return fmi2OK;
    }
    FAIL(c, "fmi2GetStatus: status kind %d is not provided", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL || value == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->s.time;
        return fmi2OK;
    }
    FAIL(c, "fmi2GetRealStatus: status kind %d is not provided", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Integer *value)
{
    (void)value;
    FAIL((fmu_instance_t *)component, "fmi2GetIntegerStatus: status kind %d is not provided",
         (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Boolean *value)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (c == NULL || value == NULL) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    FAIL(c, "fmi2GetBooleanStatus: status kind %d is not provided", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s,
                               fmi2String *value)
{
    (void)value;
    FAIL((fmu_instance_t *)component, "fmi2GetStringStatus: status kind %d is not provided",
         (int)s);
}

/* ---------------------------------------------------------------- model exchange
 *
 * The importer integrates the states; the model has no events (no event indicators, no
 * time events, no step events), so an event iteration ends at once.
 */

fmi2Status fmi2EnterEventMode(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2EnterEventMode", MODE_EVENT | MODE_CONTINUOUS)) return fmi2Error;
    c->s.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo *info)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2NewDiscreteStates", MODE_EVENT)) return fmi2Error;
    if (info == NULL) FAIL(c, "fmi2NewDiscreteStates: event info is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2EnterContinuousTimeMode", MODE_EVENT)) return fmi2Error;
    c->s.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!check_mode(c, "fmi2CompletedIntegratorStep", MODE_CONTINUOUS)) return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        FAIL(c, "fmi2CompletedIntegratorStep: a result pointer is NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    if (!check_mode(c, "fmi2SetTime", MODE_EVENT | MODE_CONTINUOUS)) return fmi2Error;
    if (!isfinite(time)) FAIL(c, "fmi2SetTime: time is not finite");
    c->s.time = time;
    c->outputs_valid = 0;
    return fmi2OK;
}

static int state_count(fmu_instance_t *c, const char *function, const void *array, size_t n)
{
    if (n != (size_t)N_STATES) {
        log_message(c, fmi2Error, "logStatusError", "%s: %u values given, the model has %d states", function,
                    (unsigned int)n, N_STATES);
        return 0;
    }
    if (n > 0 && array == NULL) {
        log_message(c, fmi2Error, "logStatusError", "%s: the array is NULL", function);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    if (!check_mode(c, "fmi2SetContinuousStates", MODE_CONTINUOUS)) return fmi2Error;
    if (!state_count(c, "fmi2SetContinuousStates", x, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i])) FAIL(c, "fmi2SetContinuousStates: %s is not finite", VARIABLES[STATE_VRS[i]].name);
        c->s.r[STATE_VRS[i]] = x[i];
    }
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    if (!check_mode(c, "fmi2GetContinuousStates", MODE_INITIALIZATION | MODE_RUNNING | MODE_TERMINATED))
        return fmi2Error;
    if (!state_count(c, "fmi2GetContinuousStates", x, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) x[i] = c->s.r[STATE_VRS[i]];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    if (!check_mode(c, "fmi2GetDerivatives", MODE_INITIALIZATION | MODE_RUNNING | MODE_TERMINATED))
        return fmi2Error;
    if (!state_count(c, "fmi2GetDerivatives", derivatives, nx)) return fmi2Error;
    if (!c->outputs_valid) evaluate(c);
    for (i = 0; i < nx; i++) derivatives[i] = c->s.r[DERIVATIVE_VRS[i]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real eventIndicators[], size_t ni)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    (void)eventIndicators;
    if (c == NULL) return fmi2Error;
    if (ni != 0) FAIL(c, "fmi2GetEventIndicators: %u asked for, the model has none", (unsigned int)ni);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx)
{
    fmu_instance_t *c = (fmu_instance_t *)component;
    size_t i;
    if (c == NULL) return fmi2Error;
    if (!state_count(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
