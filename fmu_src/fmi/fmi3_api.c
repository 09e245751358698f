/*
 * fmi3_api.c -- the FMI 3.0 entry points (Co-Simulation). Thin: argument conversion and the
 * logger callback; everything else is in fmu_core.c. All 75 fmi3* functions are exported
 * (fmpy binds every one at load time); those a Co-Simulation FMU does not support return
 * fmi3Error with a log message.
 */
#include <math.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

#define INST ((Instance *)instance)
#define ST(x) ((fmi3Status)(x))
#define NULL_GUARD()                          \
    do {                                      \
        if (!instance) return fmi3Error;      \
    } while (0)

static void sink3(Instance *inst, Status status, const char *category, const char *message) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)inst->log_cb;
    if (cb) cb((fmi3InstanceEnvironment)inst->env, (fmi3Status)status, category, message);
}

/* ---- common functions --------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    NULL_GUARD();
    return ST(fmu_set_debug_logging(INST, "fmi3SetDebugLogging", loggingOn ? true : false,
                                    nCategories, categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    (void)instanceName;
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed && !(MODEL_HAS_CLOCK && MODEL_CLOCK_EXPOSED)) {
        /* FMI 3.0, fmi3InstantiateCoSimulation: eventModeUsed may only be true if hasEventMode
         * is true (only an FMU that declares its clock has it), otherwise the FMU must raise an
         * error. */
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: eventModeUsed = true, but this FMU has no "
                       "Event Mode (hasEventMode = false in modelDescription.xml)");
        return NULL;
    }
    return (fmi3Instance)fmu_instantiate(3, instanceName, instantiationToken, instanceEnvironment,
                                         (GenericFn)logMessage, sink3, loggingOn, eventModeUsed,
                                         earlyReturnAllowed);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free(INST); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    NULL_GUARD();
    return ST(fmu_enter_initialization(INST, "fmi3EnterInitializationMode", startTime,
                                       stopTimeDefined, stopTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_exit_initialization(INST, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_enter_event_mode(INST, "fmi3EnterEventMode"));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_terminate(INST, "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_reset(INST, "fmi3Reset"));
}

/* ---- getters and setters ------------------------------------------------------------------ */
#define GET_IMPL(FN, CTYPE, VT, CONVERT)                                                       \
    size_t i;                                                                                  \
    Status st;                                                                                 \
    NULL_GUARD();                                                                              \
    if (fmu_check_array(INST, FN, valueReferences, nValueReferences, values, nValues) !=      \
        ST_OK)                                                                                 \
        return fmi3Error;                                                                      \
    st = fmu_get_begin(INST, FN, valueReferences, nValueReferences, VT);                      \
    if (st >= ST_ERROR) return ST(st);                                                         \
    for (i = 0; i < nValueReferences; ++i) {                                                   \
        double d;                                                                              \
        if (fmu_get_one(INST, FN, valueReferences[i], VT, &d) != ST_OK) return fmi3Error;     \
        values[i] = (CTYPE)(CONVERT);                                                          \
    }                                                                                          \
    return ST(st);

#define SET_IMPL(FN, VT, TODOUBLE)                                                             \
    size_t i;                                                                                  \
    NULL_GUARD();                                                                              \
    if (fmu_check_array(INST, FN, valueReferences, nValueReferences, values, nValues) !=      \
        ST_OK)                                                                                 \
        return fmi3Error;                                                                      \
    for (i = 0; i < nValueReferences; ++i) {                                                   \
        if (fmu_set_check(INST, FN, valueReferences[i], VT, (double)(TODOUBLE)) != ST_OK)     \
            return fmi3Error;                                                                  \
    }                                                                                          \
    for (i = 0; i < nValueReferences; ++i)                                                     \
        fmu_set_apply(INST, valueReferences[i], (double)(TODOUBLE));                           \
    return ST(fmu_set_end(INST, FN, valueReferences, nValueReferences));

/* A type this FMU has no variables of: any value reference is a type error. */
static fmi3Status no_such_type(fmi3Instance instance, const char *fn, const char *tname,
                               const fmi3ValueReference vr[], size_t nvr) {
    NULL_GUARD();
    if (nvr == 0) return fmi3OK;
    if (!vr) {
        fmu_log_error(INST, "%s: valueReferences is NULL", fn);
    } else if (vr[0] < (fmi3ValueReference)N_VARS) {
        fmu_log_error(INST, "%s: variable '%s' (vr %u) is of type %s, not %s (this FMU has no %s "
                            "variables)",
                      fn, VAR_TABLE[vr[0]].name, (unsigned)vr[0],
                      fmu_type_name(INST, VAR_TABLE[vr[0]].type), tname, tname);
    } else {
        fmu_log_error(INST, "%s: value reference %u does not exist", fn, (unsigned)vr[0]);
    }
    return fmi3Error;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    GET_IMPL("fmi3GetFloat64", fmi3Float64, VT_FLOAT64, d)
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    GET_IMPL("fmi3GetInt32", fmi3Int32, VT_INT32, d)
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    GET_IMPL("fmi3GetBoolean", fmi3Boolean, VT_BOOLEAN, d != 0.0)
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    SET_IMPL("fmi3SetFloat64", VT_FLOAT64, values[i])
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    SET_IMPL("fmi3SetInt32", VT_INT32, values[i])
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    SET_IMPL("fmi3SetBoolean", VT_BOOLEAN, values[i] ? 1.0 : 0.0)
}

#define NO_TYPE_GET(NAME, CTYPE, TNAME)                                                         \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                    size_t nValueReferences, CTYPE values[], size_t nValues) {                 \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return no_such_type(instance, #NAME, TNAME, valueReferences, nValueReferences);        \
    }
#define NO_TYPE_SET(NAME, CTYPE, TNAME)                                                         \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                    size_t nValueReferences, const CTYPE values[], size_t nValues) {           \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return no_such_type(instance, #NAME, TNAME, valueReferences, nValueReferences);        \
    }

NO_TYPE_GET(fmi3GetFloat32, fmi3Float32, "Float32")
NO_TYPE_GET(fmi3GetInt8, fmi3Int8, "Int8")
NO_TYPE_GET(fmi3GetUInt8, fmi3UInt8, "UInt8")
NO_TYPE_GET(fmi3GetInt16, fmi3Int16, "Int16")
NO_TYPE_GET(fmi3GetUInt16, fmi3UInt16, "UInt16")
NO_TYPE_GET(fmi3GetUInt32, fmi3UInt32, "UInt32")
NO_TYPE_GET(fmi3GetInt64, fmi3Int64, "Int64")
NO_TYPE_GET(fmi3GetUInt64, fmi3UInt64, "UInt64")
NO_TYPE_GET(fmi3GetString, fmi3String, "String")
NO_TYPE_SET(fmi3SetFloat32, fmi3Float32, "Float32")
NO_TYPE_SET(fmi3SetInt8, fmi3Int8, "Int8")
NO_TYPE_SET(fmi3SetUInt8, fmi3UInt8, "UInt8")
NO_TYPE_SET(fmi3SetInt16, fmi3Int16, "Int16")
NO_TYPE_SET(fmi3SetUInt16, fmi3UInt16, "UInt16")
NO_TYPE_SET(fmi3SetUInt32, fmi3UInt32, "UInt32")
NO_TYPE_SET(fmi3SetInt64, fmi3Int64, "Int64")
NO_TYPE_SET(fmi3SetUInt64, fmi3UInt64, "UInt64")
NO_TYPE_SET(fmi3SetString, fmi3String, "String")

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

#define MAX_CLOCKS 8

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    bool tmp[MAX_CLOCKS];
    size_t i;
    Status st;
    NULL_GUARD();
    if (nValueReferences > MAX_CLOCKS) {
        fmu_log_error(INST, "fmi3GetClock: %lu clocks requested; this FMU has at most %d",
                      (unsigned long)nValueReferences, MAX_CLOCKS);
        return fmi3Error;
    }
    if (nValueReferences > 0 && !values) {
        fmu_log_error(INST, "fmi3GetClock: values is NULL");
        return fmi3Error;
    }
    st = fmu_get_clock(INST, "fmi3GetClock", valueReferences, nValueReferences, tmp);
    if (st >= ST_ERROR) return ST(st);
    for (i = 0; i < nValueReferences; ++i) values[i] = tmp[i];
    return ST(st);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    bool tmp[MAX_CLOCKS];
    size_t i;
    NULL_GUARD();
    if (nValueReferences > MAX_CLOCKS) {
        fmu_log_error(INST, "fmi3SetClock: %lu clocks given; this FMU has at most %d",
                      (unsigned long)nValueReferences, MAX_CLOCKS);
        return fmi3Error;
    }
    if (nValueReferences > 0 && !values) {
        fmu_log_error(INST, "fmi3SetClock: values is NULL");
        return fmi3Error;
    }
    for (i = 0; i < nValueReferences; ++i) tmp[i] = values[i];
    return ST(fmu_set_clock(INST, "fmi3SetClock", valueReferences, nValueReferences, tmp));
}

/* ---- variable dependencies ---------------------------------------------------------------- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetNumberOfVariableDependencies",
                              "providesPerElementDependencies is false"));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetVariableDependencies",
                              "providesPerElementDependencies is false"));
}

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    NULL_GUARD();
    return ST(fmu_get_fmu_state(INST, "fmi3GetFMUState", (void **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    NULL_GUARD();
    return ST(fmu_set_fmu_state(INST, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    NULL_GUARD();
    return ST(fmu_free_fmu_state(INST, "fmi3FreeFMUState", (void **)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    NULL_GUARD();
    return ST(fmu_serialized_size(INST, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    NULL_GUARD();
    return ST(fmu_serialize(INST, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    NULL_GUARD();
    return ST(fmu_deserialize(INST, "fmi3DeserializeFMUState", serializedState, size,
                              (void **)FMUState));
}

/* ---- derivatives ---------------------------------------------------------------------------- */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetDirectionalDerivative",
                              "providesDirectionalDerivatives is false"));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetAdjointDerivative",
                              "providesAdjointDerivatives is false"));
}

/* ---- configuration mode ------------------------------------------------------------------- */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3EnterConfigurationMode",
                              "the FMU has no structural parameters"));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3ExitConfigurationMode",
                              "the FMU has no structural parameters"));
}

/* ---- clocks ------------------------------------------------------------------------------- */
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    bool unchanged[MAX_CLOCKS];
    size_t i;
    Status st;
    NULL_GUARD();
    if (nValueReferences > MAX_CLOCKS) {
        fmu_log_error(INST, "fmi3GetIntervalDecimal: %lu clocks requested; at most %d",
                      (unsigned long)nValueReferences, MAX_CLOCKS);
        return fmi3Error;
    }
    if (nValueReferences > 0 && !qualifiers) {
        fmu_log_error(INST, "fmi3GetIntervalDecimal: qualifiers is NULL");
        return fmi3Error;
    }
    st = fmu_get_interval(INST, "fmi3GetIntervalDecimal", valueReferences, nValueReferences,
                          intervals, unchanged);
    if (st >= ST_ERROR) return ST(st);
    for (i = 0; i < nValueReferences; ++i)
        qualifiers[i] = unchanged[i] ? fmi3IntervalUnchanged : fmi3IntervalChanged;
    return ST(st);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetIntervalFraction",
                              "clock intervals are given as decimals: use fmi3GetIntervalDecimal"));
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    NULL_GUARD();
    return ST(
        fmu_get_shift(INST, "fmi3GetShiftDecimal", valueReferences, nValueReferences, shifts));
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetShiftFraction",
                              "clock shifts are given as decimals: use fmi3GetShiftDecimal"));
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    NULL_GUARD();
    return ST(fmu_set_interval(INST, "fmi3SetIntervalDecimal", valueReferences, nValueReferences,
                               intervals));
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3SetIntervalFraction",
                              "use fmi3SetIntervalDecimal"));
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3SetShiftDecimal", "the clock shift is fixed at 0"));
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3SetShiftFraction", "the clock shift is fixed at 0"));
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3EvaluateDiscreteStates",
                              "Scheduled Execution / Model Exchange only"));
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    bool changed = false;
    Status st;
    NULL_GUARD();
    INST->terminate_requested = false;
    st = fmu_update_discrete_states(INST, "fmi3UpdateDiscreteStates", &changed);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = INST->terminate_requested;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    (void)changed;
    return ST(st);
}

/* ---- Model Exchange only ------------------------------------------------------------------ */
#define ME_ONLY(FN) return ST(fmu_unsupported(INST, FN, "Model Exchange only"))

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    NULL_GUARD();
    ME_ONLY("fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    NULL_GUARD();
    ME_ONLY("fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    NULL_GUARD();
    ME_ONLY("fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    NULL_GUARD();
    ME_ONLY("fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives;
    (void)nContinuousStates;
    NULL_GUARD();
    ME_ONLY("fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators;
    (void)nEventIndicators;
    NULL_GUARD();
    ME_ONLY("fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    NULL_GUARD();
    ME_ONLY("fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals;
    (void)nContinuousStates;
    NULL_GUARD();
    ME_ONLY("fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    NULL_GUARD();
    ME_ONLY("fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    NULL_GUARD();
    ME_ONLY("fmi3GetNumberOfContinuousStates");
}

/* ---- Co-Simulation ------------------------------------------------------------------------ */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    NULL_GUARD();
    return ST(fmu_enter_step_mode(INST, "fmi3EnterStepMode"));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0"));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    bool ev = false, early = false;
    double last = 0.0;
    Status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    NULL_GUARD();
    INST->terminate_requested = false;
    st = fmu_do_step(INST, "fmi3DoStep", currentCommunicationPoint, communicationStepSize, &ev,
                     &early, &last);
    if (eventHandlingNeeded) *eventHandlingNeeded = ev;
    if (terminateSimulation) *terminateSimulation = INST->terminate_requested;
    if (earlyReturn) *earlyReturn = early;
    if (lastSuccessfulTime) *lastSuccessfulTime = last;
    return ST(st);
}

/* ---- Scheduled Execution ------------------------------------------------------------------ */
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi3ActivateModelPartition", "Scheduled Execution only"));
}
