/* FMI 2.0 Co-Simulation and Model Exchange interface of a rehab-cosim FMU: translates FMI
 * calls to fmu_core.h. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

typedef struct {
    Core* core;
    fmi2CallbackFunctions callbacks;
} Instance;

#define ALL_MODES MODES_ALL
#define SETTABLE (MODE_INSTANTIATED | MODE_INITIALIZATION | MODES_RUNNING)
#define CORE(c) (((Instance*)(c))->core)
#define CHECK(c, modes, fn)                                                 \
    do {                                                                    \
        if (!(c)) return fmi2Error;                                         \
        if (core_check_mode(CORE(c), (modes), (fn)) != CORE_OK) return fmi2Error; \
    } while (0)

static void log_to_callback(void* env, CoreStatus status, const char* category, const char* message) {
    Instance* inst = (Instance*)env;
    if (inst->callbacks.logger)
        inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->core->name,
                               (fmi2Status)status, category, message);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    CHECK(c, ALL_MODES, "fmi2SetDebugLogging");
    CORE(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance* inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    inst = (Instance*)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->callbacks = *functions;
    inst->core = core_new(instanceName, log_to_callback, inst, loggingOn,
                          fmuType == fmi2ModelExchange);
    if (!inst->core) {
        free(inst);
        return NULL;
    }
    if ((fmuType == fmi2CoSimulation && !MODEL_HAS_CS) || (fmuType == fmi2ModelExchange && !MODEL_HAS_ME)) {
        core_log(inst->core, CORE_ERROR, "logStatusError", "fmi2Instantiate: this FMU was built "
                 "without %s", fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    } else if (!fmuGUID || strcmp(fmuGUID, MODEL_INSTANTIATION_TOKEN) != 0) {
        core_log(inst->core, CORE_ERROR, "logStatusError", "fmi2Instantiate: GUID %s does not "
                 "match this FMU (%s)", fmuGUID ? fmuGUID : "(null)", MODEL_INSTANTIATION_TOKEN);
    } else {
        return inst;
    }
    core_free(inst->core);
    free(inst);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    core_free(CORE(c));
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(c, MODE_INSTANTIATED, "fmi2SetupExperiment");
    return (fmi2Status)core_setup(CORE(c), toleranceDefined, tolerance, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(c, MODE_INSTANTIATED, "fmi2EnterInitializationMode");
    return (fmi2Status)core_enter_initialization(CORE(c));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(c, MODE_INITIALIZATION, "fmi2ExitInitializationMode");
    return (fmi2Status)core_exit_initialization(CORE(c));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK(c, MODES_RUNNING | MODE_ERROR, "fmi2Terminate");
    return (fmi2Status)core_terminate(CORE(c));
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK(c, ALL_MODES, "fmi2Reset");
    core_reset(CORE(c));
    return fmi2OK;
}

/* ---------------------------------------------------------------------- variable access */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK(c, ALL_MODES, "fmi2GetReal");
    return (fmi2Status)core_get_real(CORE(c), vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    CHECK(c, ALL_MODES, "fmi2GetInteger");
    return (fmi2Status)core_get_integer(CORE(c), vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    CHECK(c, ALL_MODES, "fmi2GetBoolean");
    return (fmi2Status)core_no_variables(CORE(c), nvr, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    CHECK(c, ALL_MODES, "fmi2GetString");
    return (fmi2Status)core_no_variables(CORE(c), nvr, "String");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    CHECK(c, SETTABLE, "fmi2SetReal");
    return (fmi2Status)core_set_real(CORE(c), vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    CHECK(c, SETTABLE, "fmi2SetInteger");
    return (fmi2Status)core_set_integer(CORE(c), vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    CHECK(c, SETTABLE, "fmi2SetBoolean");
    return (fmi2Status)core_no_variables(CORE(c), nvr, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    CHECK(c, SETTABLE, "fmi2SetString");
    return (fmi2Status)core_no_variables(CORE(c), nvr, "String");
}

/* ---------------------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
    CHECK(c, ALL_MODES & ~MODE_ERROR, "fmi2GetFMUstate");
    return (fmi2Status)core_get_state(CORE(c), state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    CHECK(c, ALL_MODES, "fmi2SetFMUstate");
    return (fmi2Status)core_set_state(CORE(c), state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
    CHECK(c, ALL_MODES, "fmi2FreeFMUstate");
    if (state) {
        core_free_state(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
    (void)state;
    CHECK(c, ALL_MODES, "fmi2SerializedFMUstateSize");
    *size = core_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    CHECK(c, ALL_MODES, "fmi2SerializeFMUstate");
    return (fmi2Status)core_serialize(CORE(c), state, (unsigned char*)bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate* state) {
    CHECK(c, ALL_MODES, "fmi2DeSerializeFMUstate");
    return (fmi2Status)core_deserialize(CORE(c), (const unsigned char*)bytes, size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK(c, MODE_INITIALIZATION | MODES_RUNNING, "fmi2GetDirectionalDerivative");
    return (fmi2Status)core_directional_derivative(CORE(c), vUnknown_ref, nUnknown, vKnown_ref,
                                                   nKnown, dvKnown, dvUnknown);
}

/* ----------------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK(c, MODE_EVENT | MODE_CONTINUOUS, "fmi2EnterEventMode");
    return (fmi2Status)core_enter_event_mode(CORE(c));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* eventInfo) {
    int x_changed = 0;
    double next = 0.0;
    CHECK(c, MODE_EVENT, "fmi2NewDiscreteStates");
    /* The whole event iteration is done here: no further call is needed. */
    if (core_event_iteration(CORE(c), 0, 1, &x_changed) != CORE_OK) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = x_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = core_next_event_time(CORE(c), &next) ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK(c, MODE_EVENT, "fmi2EnterContinuousTimeMode");
    return (fmi2Status)core_enter_continuous_time_mode(CORE(c));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, MODE_CONTINUOUS, "fmi2CompletedIntegratorStep");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return (fmi2Status)core_check_assertions(CORE(c), CORE(c)->s.time, CORE(c)->s.x);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK(c, MODE_EVENT | MODE_CONTINUOUS, "fmi2SetTime");
    return (fmi2Status)core_set_time(CORE(c), time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK(c, MODE_CONTINUOUS, "fmi2SetContinuousStates");
    return (fmi2Status)core_set_continuous_states(CORE(c), x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK(c, MODES_ME_READABLE, "fmi2GetDerivatives");
    return (fmi2Status)core_get_derivatives(CORE(c), derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    CHECK(c, MODES_ME_READABLE, "fmi2GetEventIndicators");
    return (fmi2Status)core_get_event_indicators(CORE(c), eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK(c, MODES_ME_READABLE, "fmi2GetContinuousStates");
    return (fmi2Status)core_get_continuous_states(CORE(c), x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK(c, MODES_ALL, "fmi2GetNominalsOfContinuousStates");
    return (fmi2Status)core_get_nominals(CORE(c), x_nominal, nx);
}

/* ------------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    CHECK(c, ALL_MODES, "fmi2SetRealInputDerivatives");
    if (nvr == 0) return fmi2OK;
    core_log(CORE(c), CORE_ERROR, "logStatusError", "input derivatives are not supported "
             "(canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    CHECK(c, ALL_MODES, "fmi2GetRealOutputDerivatives");
    if (nvr == 0) return fmi2OK;
    core_log(CORE(c), CORE_ERROR, "logStatusError", "output derivatives are not provided "
             "(maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, MODE_STEP, "fmi2DoStep");
    return (fmi2Status)core_do_step(CORE(c), currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK(c, MODE_STEP, "fmi2CancelStep");
    core_log(CORE(c), CORE_ERROR, "logStatusError", "fmi2CancelStep: doStep never returns fmi2Pending");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    CHECK(c, ALL_MODES, "fmi2GetStatus");
    if (s == fmi2DoStepStatus) {
        *value = CORE(c)->s.mode == MODE_ERROR ? fmi2Error : fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    CHECK(c, ALL_MODES, "fmi2GetRealStatus");
    if (s == fmi2LastSuccessfulTime) {
        *value = CORE(c)->s.last_successful_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    (void)s; (void)value;
    CHECK(c, ALL_MODES, "fmi2GetIntegerStatus");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    CHECK(c, ALL_MODES, "fmi2GetBooleanStatus");
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    (void)s; (void)value;
    CHECK(c, ALL_MODES, "fmi2GetStringStatus");
    return fmi2Discard;
}
