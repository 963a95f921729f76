/*
 * fmi3.c -- the FMI 3.0 interface (Model Exchange and Co-Simulation) of the
 * fingersim runtime.
 *
 * Every function of fmi3Functions.h is defined here. Each one traces the call
 * (category logCalls), checks the call sequence against the FMI 3 state
 * machine (MASK_* below, one bit per state) and delegates to fm_runtime.
 * All variables of the model are scalar Float64. Calls the model cannot
 * support (other variable types, clocks, configuration mode, scheduled
 * execution, output derivatives, per-element dependencies) return fmi3Error
 * with a message, or fmi3OK when they ask for nothing (nValueReferences == 0).
 * The logger may be NULL (no logging then).
 */
#include <string.h>

#include "fmi3Functions.h"
#include "fm_runtime.h"

/* ---- allowed states of every function --------------------------------- */
#define INST   FM_S_INSTANTIATED
#define INIT   FM_S_INIT
#define EVENT  FM_S_EVENT
#define CONT   FM_S_CONT
#define STEP   FM_S_STEP
#define TERM   FM_S_TERMINATED

#define MASK_Any                     FM_S_ANY
#define MASK_EnterInitializationMode INST
#define MASK_ExitInitializationMode  INIT
#define MASK_EnterEventMode          (FM_ONLY_ME | CONT)   /* CS: hasEventMode = false */
#define MASK_Terminate               (EVENT | CONT | STEP)
#define MASK_GetFloat64              (INST | INIT | EVENT | CONT | STEP | TERM)
#define MASK_SetFloat64              (INST | INIT | EVENT | CONT | STEP)
#define MASK_SetOther                (INST | INIT | EVENT | STEP)
#define MASK_GetDirectionalDerivative (INIT | EVENT | CONT | STEP | TERM)
#define MASK_EnterConfigurationMode  (INST | EVENT | STEP)
#define MASK_DiscreteStates          (EVENT | CONT | STEP)
#define MASK_UpdateDiscreteStates    EVENT
/* Model Exchange */
#define MASK_EnterContinuousTimeMode (FM_ONLY_ME | EVENT)
#define MASK_CompletedIntegratorStep (FM_ONLY_ME | CONT)
#define MASK_SetTime                 (FM_ONLY_ME | EVENT | CONT)
#define MASK_SetContinuousStates     (FM_ONLY_ME | CONT)
#define MASK_GetDerivatives          (FM_ONLY_ME | INIT | EVENT | CONT | TERM)
#define MASK_GetNominals             (FM_ONLY_ME | INST | INIT | EVENT | CONT | TERM)
/* Co-Simulation */
#define MASK_EnterStepMode           (FM_ONLY_CS | EVENT)
#define MASK_GetOutputDerivatives    (FM_ONLY_CS | STEP | TERM)
#define MASK_DoStep                  (FM_ONLY_CS | STEP)

/* Start of every function with an instance: trace, NULL check, state check. */
#define BEGIN(NAME, MASK, ...) \
    fm_instance *I = (fm_instance *)instance; \
    const char *const func = NAME; \
    if (!I) return fmi3Error; \
    fm_log_call(I, __VA_ARGS__); \
    if (!fm_check(I, func, MASK)) return fmi3Error

#define NONNULL(PTR, N) \
    if (fm_null(I, func, #PTR, (const void *)(PTR), (N))) return fmi3Error

/* All variables are scalars: nValues must equal nValueReferences. */
#define SCALARS(NVR, NV) \
    if ((NVR) != (NV)) { \
        fm_log(I, FM_ERROR, "%s: nValues = %zu, expected %zu (all variables are scalars)", func, (size_t)(NV), \
               (size_t)(NVR)); \
        return fmi3Error; \
    }

static void bridge(fm_fnptr logger, void *env, const char *instance_name, fm_status status,
                   const char *category, const char *message) {
    (void)instance_name;
    ((fmi3LogMessageCallback)logger)(env, (fmi3Status)status, category, message);
}

static fm_instance *instantiate(fm_type type, fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    fm_callbacks cb;
    memset(&cb, 0, sizeof cb);   /* calloc/free */
    cb.bridge = logMessage ? bridge : NULL;
    cb.logger = (fm_fnptr)logMessage;
    cb.env = env;
    return fm_instantiate(3, type, type == FM_MODEL_EXCHANGE ? "fmi3InstantiateModelExchange"
                                                             : "fmi3InstantiateCoSimulation",
                          instanceName, token, &cb, loggingOn);
}

/* ---- common functions ------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", MASK_Any, "fmi3SetDebugLogging(loggingOn = %d, nCategories = %zu)",
          loggingOn, nCategories);
    return (fmi3Status)fm_set_debug_logging(I, func, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    fm_instance *I;
    (void)resourcePath;
    (void)visible;
    I = instantiate(FM_MODEL_EXCHANGE, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
    if (I) fm_log_call(I, "fmi3InstantiateModelExchange(instanceName = %s)", instanceName);
    return I;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    fm_instance *I;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;            /* never returns early */
    (void)requiredIntermediateVariables; /* no intermediate update */
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {   /* modelDescription.xml: hasEventMode = "false" */
        if (logMessage && loggingOn)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: eventModeUsed = true, but this FMU has no event mode "
                       "(hasEventMode = false)");
        return NULL;
    }
    I = instantiate(FM_CO_SIMULATION, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
    if (!I) return NULL;
    fm_set_event_mode_used(I, eventModeUsed);
    fm_log_call(I, "fmi3InstantiateCoSimulation(instanceName = %s, eventModeUsed = %d)", instanceName, eventModeUsed);
    return I;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage && loggingOn)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU does not support Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    fm_instance *I = (fm_instance *)instance;
    if (!I) return;
    fm_log_call(I, "fmi3FreeInstance()");
    fm_free_instance(I);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fm_status st;
    BEGIN("fmi3EnterInitializationMode", MASK_EnterInitializationMode, "fmi3EnterInitializationMode("
          "toleranceDefined = %d, tolerance = %g, startTime = %g, stopTimeDefined = %d, stopTime = %g)",
          toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    st = fm_setup_experiment(I, func, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (st > FM_WARNING) return (fmi3Status)st;
    {
        fm_status st2 = fm_enter_initialization(I, func);
        return (fmi3Status)(st2 > st ? st2 : st);
    }
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    int next;
    BEGIN("fmi3ExitInitializationMode", MASK_ExitInitializationMode, "fmi3ExitInitializationMode()");
    next = fm_instance_type(I) == FM_MODEL_EXCHANGE || fm_event_mode_used(I) ? FM_S_EVENT : FM_S_STEP;
    return (fmi3Status)fm_exit_initialization(I, func, next);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN("fmi3EnterEventMode", MASK_EnterEventMode, "fmi3EnterEventMode()");
    (void)func;
    fm_set_machine_state(I, FM_S_EVENT);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", MASK_Terminate, "fmi3Terminate()");
    (void)func;
    fm_set_machine_state(I, FM_S_TERMINATED);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", MASK_Any, "fmi3Reset()");
    (void)func;
    return (fmi3Status)fm_reset(I);
}

/* ---- values ----------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3GetFloat64", MASK_GetFloat64, "fmi3GetFloat64(nValueReferences = %zu)", nValueReferences);
    NONNULL(valueReferences, nValueReferences);
    NONNULL(values, nValues);
    SCALARS(nValueReferences, nValues);
    return (fmi3Status)fm_get_real(I, func, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3SetFloat64", MASK_SetFloat64, "fmi3SetFloat64(nValueReferences = %zu)", nValueReferences);
    NONNULL(valueReferences, nValueReferences);
    NONNULL(values, nValues);
    SCALARS(nValueReferences, nValues);
    return (fmi3Status)fm_set_real(I, func, valueReferences, nValueReferences, values);
}

/* Getters and setters of the types this model has no variables of. */
#define NO_GET(T, CT) \
fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                      size_t nValueReferences, CT values[], size_t nValues) { \
    BEGIN("fmi3Get" #T, MASK_GetFloat64, "fmi3Get" #T "(nValueReferences = %zu)", nValueReferences); \
    (void)values; (void)nValues; \
    NONNULL(valueReferences, nValueReferences); \
    return (fmi3Status)fm_no_variables(I, func, #T, valueReferences, nValueReferences); \
}
#define NO_SET(T, CT, MASK) \
fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                      size_t nValueReferences, const CT values[], size_t nValues) { \
    BEGIN("fmi3Set" #T, MASK, "fmi3Set" #T "(nValueReferences = %zu)", nValueReferences); \
    (void)values; (void)nValues; \
    NONNULL(valueReferences, nValueReferences); \
    return (fmi3Status)fm_no_variables(I, func, #T, valueReferences, nValueReferences); \
}

NO_GET(Float32, fmi3Float32)
NO_GET(Int8, fmi3Int8)
NO_GET(UInt8, fmi3UInt8)
NO_GET(Int16, fmi3Int16)
NO_GET(UInt16, fmi3UInt16)
NO_GET(Int32, fmi3Int32)
NO_GET(UInt32, fmi3UInt32)
NO_GET(Int64, fmi3Int64)
NO_GET(UInt64, fmi3UInt64)
NO_GET(Boolean, fmi3Boolean)
NO_GET(String, fmi3String)
NO_SET(Float32, fmi3Float32, MASK_SetFloat64)
NO_SET(Int8, fmi3Int8, MASK_SetOther)
NO_SET(UInt8, fmi3UInt8, MASK_SetOther)
NO_SET(Int16, fmi3Int16, MASK_SetOther)
NO_SET(UInt16, fmi3UInt16, MASK_SetOther)
NO_SET(Int32, fmi3Int32, MASK_SetOther)
NO_SET(UInt32, fmi3UInt32, MASK_SetOther)
NO_SET(Int64, fmi3Int64, MASK_SetOther)
NO_SET(UInt64, fmi3UInt64, MASK_SetOther)
NO_SET(Boolean, fmi3Boolean, MASK_SetOther)
NO_SET(String, fmi3String, MASK_SetOther)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    BEGIN("fmi3GetBinary", MASK_GetFloat64, "fmi3GetBinary(nValueReferences = %zu)", nValueReferences);
    (void)valueSizes; (void)values; (void)nValues;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    BEGIN("fmi3SetBinary", MASK_SetOther, "fmi3SetBinary(nValueReferences = %zu)", nValueReferences);
    (void)valueSizes; (void)values; (void)nValues;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    BEGIN("fmi3GetClock", MASK_Any, "fmi3GetClock(nValueReferences = %zu)", nValueReferences);
    (void)values;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    BEGIN("fmi3SetClock", MASK_Any, "fmi3SetClock(nValueReferences = %zu)", nValueReferences);
    (void)values;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

/* ---- variable dependencies (they are in modelDescription.xml) ---------- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    BEGIN("fmi3GetNumberOfVariableDependencies", MASK_Any, "fmi3GetNumberOfVariableDependencies(%u)", valueReference);
    (void)nDependencies;
    fm_log(I, FM_ERROR, "%s: not supported (providesPerElementDependencies = false; the dependencies are in "
           "modelDescription.xml)", func);
    return fmi3Error;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    BEGIN("fmi3GetVariableDependencies", MASK_Any, "fmi3GetVariableDependencies(%u)", dependent);
    (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    fm_log(I, FM_ERROR, "%s: not supported (providesPerElementDependencies = false; the dependencies are in "
           "modelDescription.xml)", func);
    return fmi3Error;
}

/* ---- FMU state -------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3GetFMUState", MASK_Any, "fmi3GetFMUState()");
    NONNULL(FMUState, 1);
    return (fmi3Status)fm_get_fmu_state(I, func, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN("fmi3SetFMUState", MASK_Any, "fmi3SetFMUState()");
    return (fmi3Status)fm_set_fmu_state(I, func, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", MASK_Any, "fmi3FreeFMUState()");
    NONNULL(FMUState, 1);
    return (fmi3Status)fm_free_fmu_state(I, func, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", MASK_Any, "fmi3SerializedFMUStateSize()");
    NONNULL(size, 1);
    return (fmi3Status)fm_serialized_size(I, func, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN("fmi3SerializeFMUState", MASK_Any, "fmi3SerializeFMUState(size = %zu)", size);
    NONNULL(serializedState, 1);
    return (fmi3Status)fm_serialize(I, func, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN("fmi3DeserializeFMUState", MASK_Any, "fmi3DeserializeFMUState(size = %zu)", size);
    NONNULL(serializedState, 1);
    NONNULL(FMUState, 1);
    return (fmi3Status)fm_deserialize(I, func, serializedState, size, FMUState);
}

/* ---- derivatives ------------------------------------------------------ */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN("fmi3GetDirectionalDerivative", MASK_GetDirectionalDerivative,
          "fmi3GetDirectionalDerivative(nUnknowns = %zu, nKnowns = %zu)", nUnknowns, nKnowns);
    NONNULL(unknowns, nUnknowns);
    NONNULL(knowns, nKnowns);
    NONNULL(seed, nSeed);
    NONNULL(sensitivity, nSensitivity);
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        fm_log(I, FM_ERROR, "%s: nSeed = %zu and nSensitivity = %zu, expected nKnowns = %zu and nUnknowns = %zu",
               func, nSeed, nSensitivity, nKnowns, nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)fm_directional_derivative(I, func, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN("fmi3GetAdjointDerivative", MASK_GetDirectionalDerivative,
          "fmi3GetAdjointDerivative(nUnknowns = %zu, nKnowns = %zu)", nUnknowns, nKnowns);
    NONNULL(unknowns, nUnknowns);
    NONNULL(knowns, nKnowns);
    NONNULL(seed, nSeed);
    NONNULL(sensitivity, nSensitivity);
    if (nSeed != nUnknowns || nSensitivity != nKnowns) {
        fm_log(I, FM_ERROR, "%s: nSeed = %zu and nSensitivity = %zu, expected nUnknowns = %zu and nKnowns = %zu",
               func, nSeed, nSensitivity, nUnknowns, nKnowns);
        return fmi3Error;
    }
    return (fmi3Status)fm_adjoint_derivative(I, func, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

/* ---- configuration mode, clocks (not supported) ----------------------- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN("fmi3EnterConfigurationMode", MASK_EnterConfigurationMode, "fmi3EnterConfigurationMode()");
    fm_log(I, FM_ERROR, "%s: this model has no structural parameters", func);
    return fmi3Error;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitConfigurationMode", MASK_Any, "fmi3ExitConfigurationMode()");
    fm_log(I, FM_ERROR, "%s: not in configuration mode (this model has no structural parameters)", func);
    return fmi3Error;
}

/* Clock interval and shift functions: there are no clocks. */
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    BEGIN("fmi3GetIntervalDecimal", MASK_Any, "fmi3GetIntervalDecimal(nValueReferences = %zu)", nValueReferences);
    (void)intervals; (void)qualifiers;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    BEGIN("fmi3GetIntervalFraction", MASK_Any, "fmi3GetIntervalFraction(nValueReferences = %zu)", nValueReferences);
    (void)counters; (void)resolutions; (void)qualifiers;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    BEGIN("fmi3GetShiftDecimal", MASK_Any, "fmi3GetShiftDecimal(nValueReferences = %zu)", nValueReferences);
    (void)shifts;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    BEGIN("fmi3GetShiftFraction", MASK_Any, "fmi3GetShiftFraction(nValueReferences = %zu)", nValueReferences);
    (void)counters; (void)resolutions;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    BEGIN("fmi3SetIntervalDecimal", MASK_Any, "fmi3SetIntervalDecimal(nValueReferences = %zu)", nValueReferences);
    (void)intervals;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    BEGIN("fmi3SetIntervalFraction", MASK_Any, "fmi3SetIntervalFraction(nValueReferences = %zu)", nValueReferences);
    (void)counters; (void)resolutions;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    BEGIN("fmi3SetShiftDecimal", MASK_Any, "fmi3SetShiftDecimal(nValueReferences = %zu)", nValueReferences);
    (void)shifts;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    BEGIN("fmi3SetShiftFraction", MASK_Any, "fmi3SetShiftFraction(nValueReferences = %zu)", nValueReferences);
    (void)counters; (void)resolutions;
    NONNULL(valueReferences, nValueReferences);
    return (fmi3Status)fm_no_variables(I, func, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    BEGIN("fmi3EvaluateDiscreteStates", MASK_DiscreteStates, "fmi3EvaluateDiscreteStates()");
    (void)func;
    (void)I;
    return fmi3OK;   /* samples of discrete-time states happen inside fmi3DoStep only */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN("fmi3UpdateDiscreteStates", MASK_UpdateDiscreteStates, "fmi3UpdateDiscreteStates()");
    NONNULL(discreteStatesNeedUpdate, 1);
    NONNULL(terminateSimulation, 1);
    NONNULL(nominalsOfContinuousStatesChanged, 1);
    NONNULL(valuesOfContinuousStatesChanged, 1);
    NONNULL(nextEventTimeDefined, 1);
    NONNULL(nextEventTime, 1);
    *discreteStatesNeedUpdate = fmi3False;   /* no time events; samples happen inside fmi3DoStep */
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0;
    return fmi3OK;
}

/* ---- Model Exchange --------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN("fmi3EnterContinuousTimeMode", MASK_EnterContinuousTimeMode, "fmi3EnterContinuousTimeMode()");
    (void)func;
    fm_set_machine_state(I, FM_S_CONT);
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN("fmi3CompletedIntegratorStep", MASK_CompletedIntegratorStep,
          "fmi3CompletedIntegratorStep(noSetFMUStatePriorToCurrentPoint = %d)", noSetFMUStatePriorToCurrentPoint);
    NONNULL(enterEventMode, 1);
    NONNULL(terminateSimulation, 1);
    *enterEventMode = fmi3False;   /* no step events */
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN("fmi3SetTime", MASK_SetTime, "fmi3SetTime(time = %.17g)", time);
    return (fmi3Status)fm_set_time(I, func, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN("fmi3SetContinuousStates", MASK_SetContinuousStates, "fmi3SetContinuousStates(nContinuousStates = %zu)",
          nContinuousStates);
    NONNULL(continuousStates, nContinuousStates);
    return (fmi3Status)fm_set_states(I, func, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStateDerivatives", MASK_GetDerivatives,
          "fmi3GetContinuousStateDerivatives(nContinuousStates = %zu)", nContinuousStates);
    NONNULL(derivatives, nContinuousStates);
    return (fmi3Status)fm_get_derivatives(I, func, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN("fmi3GetEventIndicators", MASK_GetDerivatives, "fmi3GetEventIndicators(nEventIndicators = %zu)",
          nEventIndicators);
    return (fmi3Status)fm_get_event_indicators(I, func, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStates", MASK_GetDerivatives, "fmi3GetContinuousStates(nContinuousStates = %zu)",
          nContinuousStates);
    NONNULL(continuousStates, nContinuousStates);
    return (fmi3Status)fm_get_states(I, func, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    BEGIN("fmi3GetNominalsOfContinuousStates", MASK_GetNominals,
          "fmi3GetNominalsOfContinuousStates(nContinuousStates = %zu)", nContinuousStates);
    NONNULL(nominals, nContinuousStates);
    return (fmi3Status)fm_get_nominals(I, func, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN("fmi3GetNumberOfEventIndicators", MASK_Any, "fmi3GetNumberOfEventIndicators()");
    NONNULL(nEventIndicators, 1);
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN("fmi3GetNumberOfContinuousStates", MASK_Any, "fmi3GetNumberOfContinuousStates()");
    NONNULL(nContinuousStates, 1);
    *nContinuousStates = (size_t)fm_instance_model(I)->nx;
    return fmi3OK;
}

/* ---- Co-Simulation ---------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN("fmi3EnterStepMode", MASK_EnterStepMode, "fmi3EnterStepMode()");
    (void)func;
    fm_set_machine_state(I, FM_S_STEP);
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    BEGIN("fmi3GetOutputDerivatives", MASK_GetOutputDerivatives, "fmi3GetOutputDerivatives(nValueReferences = %zu)",
          nValueReferences);
    (void)orders; (void)values; (void)nValues;
    NONNULL(valueReferences, nValueReferences);
    if (nValueReferences == 0) return fmi3OK;
    fm_log(I, FM_ERROR, "%s: this model provides no output derivatives (maxOutputDerivativeOrder = 0; "
           "value reference %u)", func, valueReferences[0]);
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    fm_status st;
    BEGIN("fmi3DoStep", MASK_DoStep, "fmi3DoStep(currentCommunicationPoint = %.17g, communicationStepSize = %.17g, "
          "noSetFMUStatePriorToCurrentPoint = %d)", currentCommunicationPoint, communicationStepSize,
          noSetFMUStatePriorToCurrentPoint);
    NONNULL(eventHandlingNeeded, 1);
    NONNULL(terminateSimulation, 1);
    NONNULL(earlyReturn, 1);
    NONNULL(lastSuccessfulTime, 1);
    /* on fmi3Discard the FMU is back at the start of the step and stays in
     * Step Mode: the importer may retry with a smaller step */
    st = fm_do_step(I, func, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = fm_last_successful_time(I);
    return (fmi3Status)st;
}

/* ---- Scheduled Execution (not supported) ------------------------------ */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    BEGIN("fmi3ActivateModelPartition", MASK_Any, "fmi3ActivateModelPartition(clockReference = %u, "
          "activationTime = %g)", clockReference, activationTime);
    fm_log(I, FM_ERROR, "%s: this FMU does not support Scheduled Execution", func);
    return fmi3Error;
}
