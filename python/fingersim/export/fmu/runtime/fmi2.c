/*
 * fmi2.c -- the FMI 2.0 interface (Model Exchange and Co-Simulation) of the
 * fingersim runtime.
 *
 * Every function of fmi2Functions.h is defined here. Each one traces the call
 * (category logCalls), checks the call sequence against the FMI 2 state
 * machine (MASK_* below, one bit per state) and delegates to fm_runtime.
 * Calls the model cannot support (Integer/Boolean/String variables, input
 * and output derivatives, asynchronous steps) return fmi2Error with a message,
 * or fmi2OK when they ask for nothing (nvr == 0).
 */
#include <string.h>

#include "fmi2Functions.h"
#include "fm_runtime.h"

/* ---- allowed states of every function (FMI 2.0.4, tables 4.2.4/3.2.3) -- */
#define INST   FM_S_INSTANTIATED
#define INIT   FM_S_INIT
#define EVENT  FM_S_EVENT
#define CONT   FM_S_CONT
#define STEP   FM_S_STEP
#define FAILED FM_S_STEP_FAILED
#define TERM   FM_S_TERMINATED
#define ERR    FM_S_ERROR   /* entered by every call that returns fmi2Error: only getters (for debugging),
                               the FMU-state functions, SetDebugLogging, Reset and FreeInstance remain */

#define MASK_SetDebugLogging         FM_S_ANY
#define MASK_SetupExperiment         INST
#define MASK_EnterInitializationMode INST
#define MASK_ExitInitializationMode  INIT
#define MASK_Terminate               (EVENT | CONT | STEP | FAILED)
#define MASK_Reset                   FM_S_ANY
#define MASK_GetReal                 (INIT | EVENT | CONT | STEP | FAILED | TERM | ERR)
#define MASK_SetReal                 (INST | INIT | EVENT | CONT | STEP)
#define MASK_SetOther                (INST | INIT | EVENT | STEP)
#define MASK_FMUstate                FM_S_ANY
#define MASK_GetDirectionalDerivative (INIT | EVENT | CONT | STEP | FAILED | TERM | ERR)
/* Model Exchange */
#define MASK_EnterEventMode          (FM_ONLY_ME | EVENT | CONT)
#define MASK_NewDiscreteStates       (FM_ONLY_ME | EVENT)
#define MASK_EnterContinuousTimeMode (FM_ONLY_ME | EVENT)
#define MASK_CompletedIntegratorStep (FM_ONLY_ME | CONT)
#define MASK_SetTime                 (FM_ONLY_ME | EVENT | CONT)
#define MASK_SetContinuousStates     (FM_ONLY_ME | CONT)
#define MASK_GetEventIndicators      (FM_ONLY_ME | INIT | EVENT | CONT | TERM | ERR)
#define MASK_GetContinuousStates     (FM_ONLY_ME | INIT | EVENT | CONT | TERM | ERR)
#define MASK_GetDerivatives          (FM_ONLY_ME | INIT | EVENT | CONT | TERM | ERR)
#define MASK_GetNominals             (FM_ONLY_ME | INST | INIT | EVENT | CONT | TERM | ERR)
/* Co-Simulation */
#define MASK_SetRealInputDerivatives (FM_ONLY_CS | INST | INIT | STEP)
#define MASK_GetRealOutputDerivatives (FM_ONLY_CS | STEP | FAILED | TERM | ERR)
#define MASK_DoStep                  (FM_ONLY_CS | STEP)
#define MASK_CancelStep              (FM_ONLY_CS | STEP | FAILED)
#define MASK_GetStatus               (FM_ONLY_CS | STEP | FAILED | TERM | ERR)

/* Start of every function with an instance: trace, NULL check, state check. */
#define BEGIN(NAME, MASK, ...) \
    fm_instance *I = (fm_instance *)c; \
    const char *const func = NAME; \
    if (!I) return fmi2Error; \
    fm_log_call(I, __VA_ARGS__); \
    if (!fm_check(I, func, MASK)) return fmi2Error

#define NONNULL(PTR, N) \
    if (fm_null(I, func, #PTR, (const void *)(PTR), (N))) return fmi2Error

/* Passes a finished message to the importer's printf-style logger. */
static void bridge(fm_fnptr logger, void *env, const char *instance_name, fm_status status,
                   const char *category, const char *message) {
    char buf[2048];
    size_t i, j = 0;
    for (i = 0; message[i] && j + 2 < sizeof buf; i++) {   /* the message is a format */
        if (message[i] == '%') buf[j++] = '%';
        buf[j++] = message[i];
    }
    buf[j] = '\0';
    ((fmi2CallbackLogger)logger)(env, instance_name, (fmi2Status)status, category, buf);
}

/* ---- common functions ------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", MASK_SetDebugLogging, "fmi2SetDebugLogging(loggingOn = %d, nCategories = %zu)",
          loggingOn, nCategories);
    return (fmi2Status)fm_set_debug_logging(I, func, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    fm_callbacks cb;
    fm_instance *I;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;   /* nobody to tell */
    cb.bridge = bridge;
    cb.logger = (fm_fnptr)functions->logger;
    cb.env = functions->componentEnvironment;
    cb.alloc = functions->allocateMemory;
    cb.free = functions->freeMemory;
    if (!functions->allocateMemory || !functions->freeMemory) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                          "logStatusError", "fmi2Instantiate: allocateMemory and freeMemory must not be NULL");
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                          "logStatusError", "fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation");
        return NULL;
    }
    I = fm_instantiate(2, fmuType == fmi2ModelExchange ? FM_MODEL_EXCHANGE : FM_CO_SIMULATION,
                       "fmi2Instantiate", instanceName, fmuGUID, &cb, loggingOn);
    if (I) fm_log_call(I, "fmi2Instantiate(instanceName = %s, fmuType = %s)", instanceName,
                       fmuType == fmi2ModelExchange ? "fmi2ModelExchange" : "fmi2CoSimulation");
    return I;
}

void fmi2FreeInstance(fmi2Component c) {
    fm_instance *I = (fm_instance *)c;
    if (!I) return;
    fm_log_call(I, "fmi2FreeInstance()");
    fm_free_instance(I);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", MASK_SetupExperiment, "fmi2SetupExperiment(toleranceDefined = %d, "
          "tolerance = %g, startTime = %g, stopTimeDefined = %d, stopTime = %g)",
          toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    return (fmi2Status)fm_setup_experiment(I, func, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                           stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", MASK_EnterInitializationMode, "fmi2EnterInitializationMode()");
    return (fmi2Status)fm_enter_initialization(I, func);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN("fmi2ExitInitializationMode", MASK_ExitInitializationMode, "fmi2ExitInitializationMode()");
    return (fmi2Status)fm_exit_initialization(I, func,
                                              fm_instance_type(I) == FM_MODEL_EXCHANGE ? FM_S_EVENT : FM_S_STEP);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate", MASK_Terminate, "fmi2Terminate()");
    (void)func;
    fm_set_machine_state(I, FM_S_TERMINATED);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", MASK_Reset, "fmi2Reset()");
    (void)func;
    return (fmi2Status)fm_reset(I);
}

/* ---- values ----------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN("fmi2GetReal", MASK_GetReal, "fmi2GetReal(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_get_real(I, func, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", MASK_GetReal, "fmi2GetInteger(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "Integer", vr, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", MASK_GetReal, "fmi2GetBoolean(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "Boolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN("fmi2GetString", MASK_GetReal, "fmi2GetString(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "String", vr, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", MASK_SetReal, "fmi2SetReal(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_set_real(I, func, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", MASK_SetOther, "fmi2SetInteger(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "Integer", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", MASK_SetOther, "fmi2SetBoolean(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "Boolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString", MASK_SetOther, "fmi2SetString(nvr = %zu)", nvr);
    NONNULL(vr, nvr);
    NONNULL(value, nvr);
    return (fmi2Status)fm_no_variables(I, func, "String", vr, nvr);
}

/* ---- FMU state -------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", MASK_FMUstate, "fmi2GetFMUstate()");
    NONNULL(FMUstate, 1);
    return (fmi2Status)fm_get_fmu_state(I, func, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", MASK_FMUstate, "fmi2SetFMUstate()");
    /* restores the machine state too: after a discarded step (stepFailed)
     * the instance is back in stepComplete */
    return (fmi2Status)fm_set_fmu_state(I, func, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", MASK_FMUstate, "fmi2FreeFMUstate()");
    NONNULL(FMUstate, 1);
    return (fmi2Status)fm_free_fmu_state(I, func, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", MASK_FMUstate, "fmi2SerializedFMUstateSize()");
    NONNULL(size, 1);
    return (fmi2Status)fm_serialized_size(I, func, FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    BEGIN("fmi2SerializeFMUstate", MASK_FMUstate, "fmi2SerializeFMUstate(size = %zu)", size);
    NONNULL(serializedState, 1);
    return (fmi2Status)fm_serialize(I, func, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", MASK_FMUstate, "fmi2DeSerializeFMUstate(size = %zu)", size);
    NONNULL(serializedState, 1);
    NONNULL(FMUstate, 1);
    return (fmi2Status)fm_deserialize(I, func, (const unsigned char *)serializedState, size, FMUstate);
}

/* ---- derivatives ------------------------------------------------------ */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", MASK_GetDirectionalDerivative,
          "fmi2GetDirectionalDerivative(nUnknown = %zu, nKnown = %zu)", nUnknown, nKnown);
    NONNULL(vUnknown_ref, nUnknown);
    NONNULL(dvUnknown, nUnknown);
    NONNULL(vKnown_ref, nKnown);
    NONNULL(dvKnown, nKnown);
    return (fmi2Status)fm_directional_derivative(I, func, vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                                 dvKnown, dvUnknown);
}

/* ---- Model Exchange --------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN("fmi2EnterEventMode", MASK_EnterEventMode, "fmi2EnterEventMode()");
    (void)func;
    fm_set_machine_state(I, FM_S_EVENT);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    BEGIN("fmi2NewDiscreteStates", MASK_NewDiscreteStates, "fmi2NewDiscreteStates()");
    NONNULL(eventInfo, 1);
    /* no time events: Model Exchange exists only for models without
     * discrete-time states (those are cs_only, see fm_model.h) */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN("fmi2EnterContinuousTimeMode", MASK_EnterContinuousTimeMode, "fmi2EnterContinuousTimeMode()");
    (void)func;
    fm_set_machine_state(I, FM_S_CONT);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN("fmi2CompletedIntegratorStep", MASK_CompletedIntegratorStep,
          "fmi2CompletedIntegratorStep(noSetFMUStatePriorToCurrentPoint = %d)", noSetFMUStatePriorToCurrentPoint);
    NONNULL(enterEventMode, 1);
    NONNULL(terminateSimulation, 1);
    *enterEventMode = fmi2False;   /* no step events */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN("fmi2SetTime", MASK_SetTime, "fmi2SetTime(time = %.17g)", time);
    return (fmi2Status)fm_set_time(I, func, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN("fmi2SetContinuousStates", MASK_SetContinuousStates, "fmi2SetContinuousStates(nx = %zu)", nx);
    NONNULL(x, nx);
    return (fmi2Status)fm_set_states(I, func, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN("fmi2GetDerivatives", MASK_GetDerivatives, "fmi2GetDerivatives(nx = %zu)", nx);
    NONNULL(derivatives, nx);
    return (fmi2Status)fm_get_derivatives(I, func, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN("fmi2GetEventIndicators", MASK_GetEventIndicators, "fmi2GetEventIndicators(ni = %zu)", ni);
    return (fmi2Status)fm_get_event_indicators(I, func, eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN("fmi2GetContinuousStates", MASK_GetContinuousStates, "fmi2GetContinuousStates(nx = %zu)", nx);
    NONNULL(x, nx);
    return (fmi2Status)fm_get_states(I, func, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN("fmi2GetNominalsOfContinuousStates", MASK_GetNominals, "fmi2GetNominalsOfContinuousStates(nx = %zu)", nx);
    NONNULL(x_nominal, nx);
    return (fmi2Status)fm_get_nominals(I, func, x_nominal, nx);
}

/* ---- Co-Simulation ---------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", MASK_SetRealInputDerivatives, "fmi2SetRealInputDerivatives(nvr = %zu)", nvr);
    (void)order;
    (void)value;
    NONNULL(vr, nvr);
    if (nvr == 0) return fmi2OK;
    fm_log(I, FM_ERROR, "%s: this model cannot interpolate inputs (canInterpolateInputs = false; value reference %u)",
           func, vr[0]);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", MASK_GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives(nvr = %zu)", nvr);
    (void)order;
    (void)value;
    NONNULL(vr, nvr);
    if (nvr == 0) return fmi2OK;
    fm_log(I, FM_ERROR, "%s: this model provides no output derivatives (maxOutputDerivativeOrder = 0; "
           "value reference %u)", func, vr[0]);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    fm_status st;
    BEGIN("fmi2DoStep", MASK_DoStep, "fmi2DoStep(currentCommunicationPoint = %.17g, communicationStepSize = %.17g, "
          "noSetFMUStatePriorToCurrentPoint = %d)", currentCommunicationPoint, communicationStepSize,
          noSetFMUStatePriorToCurrentPoint);
    st = fm_do_step(I, func, currentCommunicationPoint, communicationStepSize);
    if (st == FM_DISCARD) fm_set_machine_state(I, FM_S_STEP_FAILED);
    return (fmi2Status)st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN("fmi2CancelStep", MASK_CancelStep, "fmi2CancelStep()");
    fm_log(I, FM_ERROR, "%s: no step is in progress (fmi2DoStep never returns fmi2Pending)", func);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", MASK_GetStatus, "fmi2GetStatus(s = %d)", (int)s);
    NONNULL(value, 1);
    if (s == fmi2DoStepStatus) {
        *value = (fmi2Status)fm_last_step_status(I);
        return fmi2OK;
    }
    fm_log(I, FM_DISCARD, "%s: status kind %d is not available (only fmi2DoStepStatus)", func, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", MASK_GetStatus, "fmi2GetRealStatus(s = %d)", (int)s);
    NONNULL(value, 1);
    if (s == fmi2LastSuccessfulTime) {
        *value = fm_last_successful_time(I);
        return fmi2OK;
    }
    fm_log(I, FM_DISCARD, "%s: status kind %d is not available (only fmi2LastSuccessfulTime)", func, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", MASK_GetStatus, "fmi2GetIntegerStatus(s = %d)", (int)s);
    (void)value;
    fm_log(I, FM_DISCARD, "%s: status kind %d is not available (there are no integer status values)", func, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", MASK_GetStatus, "fmi2GetBooleanStatus(s = %d)", (int)s);
    NONNULL(value, 1);
    if (s == fmi2Terminated) {
        *value = fmi2False;   /* the model never asks to terminate */
        return fmi2OK;
    }
    fm_log(I, FM_DISCARD, "%s: status kind %d is not available (only fmi2Terminated)", func, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", MASK_GetStatus, "fmi2GetStringStatus(s = %d)", (int)s);
    (void)value;
    fm_log(I, FM_DISCARD, "%s: status kind %d is not available (fmi2DoStep never returns fmi2Pending)", func, (int)s);
    return fmi2Discard;
}
