/* FMI 3.0 Co-Simulation and Model Exchange interface of a rehab-cosim FMU: translates FMI
 * calls to fmu_core.h. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef struct {
    Core* core;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Instance;

#define ALL_MODES MODES_ALL
#define SETTABLE (MODE_INSTANTIATED | MODE_INITIALIZATION | MODES_RUNNING)
#define CORE(c) (((Instance*)(c))->core)
#define CHECK(c, modes, fn)                                                 \
    do {                                                                    \
        if (!(c)) return fmi3Error;                                         \
        if (core_check_mode(CORE(c), (modes), (fn)) != CORE_OK) return fmi3Error; \
    } while (0)

static void log_to_callback(void* env, CoreStatus status, const char* category, const char* message) {
    Instance* inst = (Instance*)env;
    if (inst->log_message) inst->log_message(inst->environment, (fmi3Status)status, category, message);
}

static fmi3Status unsupported(fmi3Instance c, const char* function) {
    if (!c) return fmi3Error;
    core_log(CORE(c), CORE_ERROR, "logStatusError", "%s is not supported by this FMU", function);
    return fmi3Error;
}

static fmi3Status scalar_values(fmi3Instance c, size_t nvr, size_t nValues, const char* function) {
    if (nvr == nValues) return fmi3OK;
    core_log(CORE(c), CORE_ERROR, "logStatusError", "%s: %u values for %u value references "
             "(the model has no array variables)", function, (unsigned)nValues, (unsigned)nvr);
    return fmi3Error;
}

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    CHECK(c, ALL_MODES, "fmi3SetDebugLogging");
    CORE(c)->logging_on = loggingOn;
    return fmi3OK;
}

/* A new instance, or NULL (logged) if the token does not match. */
static Instance* new_instance(fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                              int model_exchange, fmi3InstanceEnvironment environment,
                              fmi3LogMessageCallback logMessage, const char* function) {
    Instance* inst = (Instance*)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->environment = environment;
    inst->log_message = logMessage;
    inst->core = core_new(name, log_to_callback, inst, loggingOn, model_exchange);
    if (!inst->core) {
        free(inst);
        return NULL;
    }
    if (token && strcmp(token, MODEL_INSTANTIATION_TOKEN) == 0) return inst;
    core_log(inst->core, CORE_ERROR, "logStatusError", "%s: instantiation token %s does not "
             "match this FMU (%s)", function, token ? token : "(null)", MODEL_INSTANTIATION_TOKEN);
    core_free(inst->core);
    free(inst);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance* inst;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    inst = new_instance(instanceName, instantiationToken, loggingOn, 0, instanceEnvironment,
                        logMessage, "fmi3InstantiateCoSimulation");
    if (!inst) return NULL;
    if (!MODEL_HAS_CS) {
        core_log(inst->core, CORE_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: this "
                 "FMU was built without Co-Simulation");
    } else if (eventModeUsed) {
        core_log(inst->core, CORE_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: this "
                 "FMU has no event mode (hasEventMode is false)");
    } else if (nRequiredIntermediateVariables > 0) {
        core_log(inst->core, CORE_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: "
                 "intermediate updates are not provided");
    } else {
        return inst;
    }
    core_free(inst->core);
    free(inst);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    Instance* inst;
    (void)resourcePath; (void)visible;
    inst = new_instance(instanceName, instantiationToken, loggingOn, 1, instanceEnvironment,
                        logMessage, "fmi3InstantiateModelExchange");
    if (!inst || MODEL_HAS_ME) return inst;
    core_log(inst->core, CORE_ERROR, "logStatusError", "fmi3InstantiateModelExchange: this FMU "
             "was built without Model Exchange");
    core_free(inst->core);
    free(inst);
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation and "
                   "Model Exchange, not Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    core_free(CORE(c));
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi3Status status;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(c, MODE_INSTANTIATED, "fmi3EnterInitializationMode");
    status = (fmi3Status)core_setup(CORE(c), toleranceDefined, tolerance, startTime);
    if (status != fmi3OK) return status;
    return (fmi3Status)core_enter_initialization(CORE(c));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    CHECK(c, MODE_INITIALIZATION, "fmi3ExitInitializationMode");
    return (fmi3Status)core_exit_initialization(CORE(c));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    CHECK(c, MODE_EVENT | MODE_CONTINUOUS, "fmi3EnterEventMode");
    return (fmi3Status)core_enter_event_mode(CORE(c));
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    CHECK(c, MODES_RUNNING | MODE_ERROR, "fmi3Terminate");
    return (fmi3Status)core_terminate(CORE(c));
}

fmi3Status fmi3Reset(fmi3Instance c) {
    CHECK(c, ALL_MODES, "fmi3Reset");
    core_reset(CORE(c));
    return fmi3OK;
}

/* ---------------------------------------------------------------------- variable access */

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    CHECK(c, ALL_MODES, "fmi3GetFloat64");
    if (scalar_values(c, nvr, nValues, "fmi3GetFloat64") != fmi3OK) return fmi3Error;
    return (fmi3Status)core_get_real(CORE(c), vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    CHECK(c, SETTABLE, "fmi3SetFloat64");
    if (scalar_values(c, nvr, nValues, "fmi3SetFloat64") != fmi3OK) return fmi3Error;
    return (fmi3Status)core_set_real(CORE(c), vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    CHECK(c, ALL_MODES, "fmi3GetInt32");
    if (scalar_values(c, nvr, nValues, "fmi3GetInt32") != fmi3OK) return fmi3Error;
    return (fmi3Status)core_get_integer(CORE(c), vr, nvr, values);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    CHECK(c, SETTABLE, "fmi3SetInt32");
    if (scalar_values(c, nvr, nValues, "fmi3SetInt32") != fmi3OK) return fmi3Error;
    return (fmi3Status)core_set_integer(CORE(c), vr, nvr, values);
}

/* Types the model has no variables of: any value reference is unknown. */
#define NO_VARIABLES(Type, CType)                                                         \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,   \
                             CType values[], size_t nValues) {                            \
        (void)vr; (void)values; (void)nValues;                                            \
        CHECK(c, ALL_MODES, "fmi3Get" #Type);                                             \
        return (fmi3Status)core_no_variables(CORE(c), nvr, #Type);                        \
    }                                                                                     \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,   \
                             const CType values[], size_t nValues) {                      \
        (void)vr; (void)values; (void)nValues;                                            \
        CHECK(c, SETTABLE, "fmi3Set" #Type);                                              \
        return (fmi3Status)core_no_variables(CORE(c), nvr, #Type);                        \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    CHECK(c, ALL_MODES, "fmi3GetBinary");
    return (fmi3Status)core_no_variables(CORE(c), nvr, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    CHECK(c, SETTABLE, "fmi3SetBinary");
    return (fmi3Status)core_no_variables(CORE(c), nvr, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    CHECK(c, ALL_MODES, "fmi3GetClock");
    return (fmi3Status)core_no_variables(CORE(c), nvr, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)values;
    CHECK(c, SETTABLE, "fmi3SetClock");
    return (fmi3Status)core_no_variables(CORE(c), nvr, "Clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t* n) {
    (void)vr; (void)n;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies (see ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies (see ModelStructure)");
}

/* ---------------------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState* state) {
    CHECK(c, ALL_MODES & ~MODE_ERROR, "fmi3GetFMUState");
    return (fmi3Status)core_get_state(CORE(c), state);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    CHECK(c, ALL_MODES, "fmi3SetFMUState");
    return (fmi3Status)core_set_state(CORE(c), state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState* state) {
    CHECK(c, ALL_MODES, "fmi3FreeFMUState");
    if (state) {
        core_free_state(*state);
        *state = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t* size) {
    (void)state;
    CHECK(c, ALL_MODES, "fmi3SerializedFMUStateSize");
    *size = core_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    CHECK(c, ALL_MODES, "fmi3SerializeFMUState");
    return (fmi3Status)core_serialize(CORE(c), state, bytes, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState* state) {
    CHECK(c, ALL_MODES, "fmi3DeserializeFMUState");
    return (fmi3Status)core_deserialize(CORE(c), bytes, size, state);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    CHECK(c, MODE_INITIALIZATION | MODES_RUNNING, "fmi3GetDirectionalDerivative");
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        core_log(CORE(c), CORE_ERROR, "logStatusError", "fmi3GetDirectionalDerivative: %u seeds "
                 "for %u knowns, %u sensitivities for %u unknowns (the model has no arrays)",
                 (unsigned)nSeed, (unsigned)nKnowns, (unsigned)nSensitivity, (unsigned)nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)core_directional_derivative(CORE(c), unknowns, nUnknowns, knowns, nKnowns,
                                                   seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative");
}

/* ----------------------------------------------------- clocks, configuration: not provided */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return unsupported(c, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return unsupported(c, "fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return unsupported(c, "fmi3EvaluateDiscreteStates"); }

/* ----------------------------------------------------------------------- model exchange */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    int x_changed = 0, defined;
    double next = 0.0;
    CHECK(c, MODE_EVENT, "fmi3UpdateDiscreteStates");
    /* The whole event iteration is done here; the FMI 3 arguments may be NULL. */
    if (core_event_iteration(CORE(c), 0, 1, &x_changed) != CORE_OK) return fmi3Error;
    defined = core_next_event_time(CORE(c), &next);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = x_changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = defined ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = next;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    CHECK(c, MODE_EVENT, "fmi3EnterContinuousTimeMode");
    return (fmi3Status)core_enter_continuous_time_mode(CORE(c));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, MODE_CONTINUOUS, "fmi3CompletedIntegratorStep");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return (fmi3Status)core_check_assertions(CORE(c), CORE(c)->s.time, CORE(c)->s.x);
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    CHECK(c, MODE_EVENT | MODE_CONTINUOUS, "fmi3SetTime");
    return (fmi3Status)core_set_time(CORE(c), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    CHECK(c, MODE_CONTINUOUS, "fmi3SetContinuousStates");
    return (fmi3Status)core_set_continuous_states(CORE(c), x, nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    CHECK(c, MODES_ME_READABLE, "fmi3GetContinuousStateDerivatives");
    return (fmi3Status)core_get_derivatives(CORE(c), dx, nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    CHECK(c, MODES_ME_READABLE, "fmi3GetEventIndicators");
    return (fmi3Status)core_get_event_indicators(CORE(c), z, nz);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    CHECK(c, MODES_ME_READABLE, "fmi3GetContinuousStates");
    return (fmi3Status)core_get_continuous_states(CORE(c), x, nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    CHECK(c, ALL_MODES, "fmi3GetNominalsOfContinuousStates");
    return (fmi3Status)core_get_nominals(CORE(c), nominals, nx);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) {
    CHECK(c, ALL_MODES, "fmi3GetNumberOfEventIndicators");
    *n = MODEL_NR;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) {
    CHECK(c, ALL_MODES, "fmi3GetNumberOfContinuousStates");
    *n = MODEL_NX;
    return fmi3OK;
}

/* ------------------------------------------------------------------------ co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterStepMode (without event mode, fmi3ExitInitializationMode enters step mode)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    CHECK(c, ALL_MODES, "fmi3GetOutputDerivatives");
    if (nvr == 0) return fmi3OK;
    return unsupported(c, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    fmi3Status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, MODE_STEP, "fmi3DoStep");
    status = (fmi3Status)core_do_step(CORE(c), currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = CORE(c)->s.last_successful_time;
    return status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition");
}
