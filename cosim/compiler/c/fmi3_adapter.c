/* FMI 3.0 Co-Simulation over the shared FMI 2.0 framework of mnekf-cosim.
 *
 * Included after fmi2_framework.c (see the FMU's all.c) when the FMU is built with
 * `cosim build-fmu --fmi-version 3`. Each fmi3 call is the framework's fmi2 call on the
 * same instance: the model, its RK4 integration, the parameter checks and the FMU state are
 * one implementation for both versions. The FMU has no event mode, no early return and no
 * clocks (hasEventMode="false"); its variables are Float64 scalars plus the independent
 * variable time (value reference N_REALS). The functions of FMI 3.0 it does not provide are
 * in fmi3_refusals.c, generated from fmi3FunctionTypes.h: each logs why and returns
 * fmi3Error (or NULL).
 */
#include "fmi3Functions.h"

#define VR_TIME N_REALS

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    fmi2Component inner;
} fmi3_instance_t;

/* The framework logs through an FMI 2.0 logger (a printf format with no arguments, '%'
   doubled); its text goes on to the FMI 3.0 callback as the plain message. */
static void fmi3_log_bridge(fmi2ComponentEnvironment environment, fmi2String name, fmi2Status status,
                            fmi2String category, fmi2String message, ...)
{
    fmi3_instance_t *w = (fmi3_instance_t *)environment;
    char text[1024];
    va_list args;
    (void)name;
    if (w == NULL || w->log == NULL) return;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    w->log(w->environment, (fmi3Status)status, category, text);
}

static void fmi3_log_error(fmi3Instance instance, const char *text)
{
    fmi3_instance_t *w = (fmi3_instance_t *)instance;
    if (w != NULL && w->log != NULL) w->log(w->environment, fmi3Error, "logStatusError", text);
}

static void fmi3_refuse(fmi3Instance instance, const char *function)
{
    char text[256];
    snprintf(text, sizeof text, "%s is not provided by this FMU", function);
    fmi3_log_error(instance, text);
}

#define INNER(instance) (((fmi3_instance_t *)(instance))->inner)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2SetDebugLogging(INNER(instance), loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    fmi3_instance_t *w;
    fmi2CallbackFunctions callbacks;
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    w = (fmi3_instance_t *)calloc(1, sizeof *w);
    if (w == NULL) return NULL;
    w->environment = instanceEnvironment;
    w->log = logMessage;
    if (eventModeUsed) {
        fmi3_refuse(w, "fmi3InstantiateCoSimulation with eventModeUsed (the FMU has no event mode)");
        free(w);
        return NULL;
    }
    callbacks.logger = fmi3_log_bridge;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;
    callbacks.stepFinished = NULL;
    callbacks.componentEnvironment = w;
    w->inner = fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, resourcePath, &callbacks,
                               visible, loggingOn);
    if (w->inner == NULL) {
        free(w);
        return NULL;
    }
    return w;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (instance == NULL) return;
    fmi2FreeInstance(INNER(instance));
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmi2Status status;
    if (instance == NULL) return fmi3Error;
    status = fmi2SetupExperiment(INNER(instance), toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (status > fmi2Warning) return (fmi3Status)status;
    return (fmi3Status)fmi2EnterInitializationMode(INNER(instance));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2ExitInitializationMode(INNER(instance)); /* no event mode: step mode */
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2Terminate(INNER(instance));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2Reset(INNER(instance));
}

/* The arrays of a get or set call: one value per value reference (every variable is a
   scalar) and, when there are any, neither array NULL. */
static int scalar_values(fmi3Instance instance, const char *function, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const void *values, size_t nValues)
{
    char text[160];
    if (nValues != nValueReferences) {
        snprintf(text, sizeof text, "%s: %u values for %u scalar variables", function, (unsigned int)nValues,
                 (unsigned int)nValueReferences);
        fmi3_log_error(instance, text);
        return 0;
    }
    if (nValueReferences > 0 && (valueReferences == NULL || values == NULL)) {
        snprintf(text, sizeof text, "%s: the %s array is NULL", function,
                 valueReferences == NULL ? "valueReferences" : "values");
        fmi3_log_error(instance, text);
        return 0;
    }
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    fmu_instance_t *c;
    size_t i;
    if (instance == NULL) return fmi3Error;
    if (!scalar_values(instance, "fmi3GetFloat64", valueReferences, nValueReferences, values, nValues))
        return fmi3Error;
    c = (fmu_instance_t *)INNER(instance);
    for (i = 0; i < nValueReferences; i++) {
        fmi2Status status;
        if (valueReferences[i] == VR_TIME) {
            values[i] = c->s.time;
            continue;
        }
        status = fmi2GetReal(c, &valueReferences[i], 1, &values[i]);
        if (status > fmi2Warning) return (fmi3Status)status;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    if (instance == NULL) return fmi3Error;
    if (!scalar_values(instance, "fmi3SetFloat64", valueReferences, nValueReferences, values, nValues))
        return fmi3Error;
    return (fmi3Status)fmi2SetReal(INNER(instance), valueReferences, nValueReferences, values);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    fmi2Status status;
    if (instance == NULL) return fmi3Error;
    status = fmi2DoStep(INNER(instance), currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = ((fmu_instance_t *)INNER(instance))->s.time;
    return (fmi3Status)status;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2GetFMUstate(INNER(instance), (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2SetFMUstate(INNER(instance), (fmi2FMUstate)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2FreeFMUstate(INNER(instance), (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2SerializedFMUstateSize(INNER(instance), (fmi2FMUstate)FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2SerializeFMUstate(INNER(instance), (fmi2FMUstate)FMUState, (fmi2Byte *)serializedState,
                                             size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fmi2DeSerializeFMUstate(INNER(instance), (const fmi2Byte *)serializedState, size,
                                               (fmi2FMUstate *)FMUState);
}
