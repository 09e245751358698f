/*
 * fmi2_api.c -- the FMI 2.0 entry points (Co-Simulation). Thin: argument conversion and the
 * logger callback; everything else is in fmu_core.c. All fmi2* functions of fmi2Functions.h are
 * exported; the Model Exchange ones and the asynchronous-step ones return fmi2Error with a log
 * message. FMI 2 has no clocks: a clocked model samples internally inside fmi2DoStep.
 */
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

#define INST ((Instance *)c)
#define ST(x) ((fmi2Status)(x))
#define NULL_GUARD()                      \
    do {                                  \
        if (!c) return fmi2Error;         \
    } while (0)

/* fmi2CallbackLogger's message is a printf format (importers such as fmpy format it with the
 * variadic arguments): the finished text goes out with every '%' doubled, so that a '%' the FMU
 * echoes from the importer (GUID, instance name, log category) is printed, never read as a
 * directive. ("%s" with the text as argument would be as safe for a formatting importer, but an
 * importer that prints the format as it is would then show "%s" for every message; the doubled
 * '%' costs such an importer only a cosmetic "%%" where the text has a '%'.) */
static void escape_percent(const char *message, char *out, size_t n) {
    size_t j = 0;
    for (; *message && j + 2 < n; ++message) {
        if (*message == '%') out[j++] = '%';
        out[j++] = *message;
    }
    out[j] = '\0';
}

static void sink2(Instance *inst, Status status, const char *category, const char *message) {
    fmi2CallbackLogger cb = (fmi2CallbackLogger)inst->log_cb;
    char text[2 * FMU_LOG_MESSAGE_MAX + 1];
    if (!cb) return;
    escape_percent(message, text, sizeof text);
    cb((fmi2ComponentEnvironment)inst->env, inst->instance_name, (fmi2Status)status, category,
       text);
}

/* ---- common functions --------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    NULL_GUARD();
    return ST(fmu_set_debug_logging(INST, "fmi2SetDebugLogging", loggingOn ? true : false,
                                    nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    GenericFn logger = NULL;
    void *env = NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions) {
        logger = (GenericFn)functions->logger;
        env = functions->componentEnvironment;
    }
    if (fmuType != fmi2CoSimulation) {
        if (functions && functions->logger)
            functions->logger(env, instanceName ? instanceName : "", fmi2Error, "logStatusError",
                              "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    return (fmi2Component)fmu_instantiate(2, instanceName, fmuGUID, env, logger, sink2,
                                          loggingOn ? true : false, false, false);
}

void fmi2FreeInstance(fmi2Component c) { fmu_free(INST); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    NULL_GUARD();
    if (fmu_check_mode(INST, "fmi2SetupExperiment", M_INST) != ST_OK) return fmi2Error;
    INST->s.start_time = startTime;
    INST->s.time = startTime;
    INST->stop_time_defined = stopTimeDefined ? true : false;
    INST->stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    NULL_GUARD();
    return ST(fmu_enter_initialization(INST, "fmi2EnterInitializationMode", INST->s.start_time,
                                       INST->stop_time_defined, INST->stop_time));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    NULL_GUARD();
    return ST(fmu_exit_initialization(INST, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    NULL_GUARD();
    return ST(fmu_terminate(INST, "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component c) {
    NULL_GUARD();
    return ST(fmu_reset(INST, "fmi2Reset"));
}

/* ---- getters and setters ------------------------------------------------------------------ */
#define GET_IMPL(FN, CTYPE, VT, CONVERT)                                                       \
    size_t i;                                                                                  \
    Status st;                                                                                 \
    NULL_GUARD();                                                                              \
    if (fmu_check_array(INST, FN, vr, nvr, value, nvr) != ST_OK) return fmi2Error;            \
    st = fmu_get_begin(INST, FN, vr, nvr, VT);                                                 \
    if (st >= ST_ERROR) return ST(st);                                                         \
    for (i = 0; i < nvr; ++i) {                                                                \
        double d;                                                                              \
        if (fmu_get_one(INST, FN, vr[i], VT, &d) != ST_OK) return fmi2Error;                  \
        value[i] = (CTYPE)(CONVERT);                                                           \
    }                                                                                          \
    return ST(st);

#define SET_IMPL(FN, VT, TODOUBLE)                                                             \
    size_t i;                                                                                  \
    NULL_GUARD();                                                                              \
    if (fmu_check_array(INST, FN, vr, nvr, value, nvr) != ST_OK) return fmi2Error;            \
    for (i = 0; i < nvr; ++i) {                                                                \
        if (fmu_set_check(INST, FN, vr[i], VT, (double)(TODOUBLE)) != ST_OK) return fmi2Error; \
    }                                                                                          \
    for (i = 0; i < nvr; ++i) fmu_set_apply(INST, vr[i], (double)(TODOUBLE));                  \
    return ST(fmu_set_end(INST, FN, vr, nvr));

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    GET_IMPL("fmi2GetReal", fmi2Real, VT_FLOAT64, d)
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    GET_IMPL("fmi2GetInteger", fmi2Integer, VT_INT32, d)
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    GET_IMPL("fmi2GetBoolean", fmi2Boolean, VT_BOOLEAN, d != 0.0 ? fmi2True : fmi2False)
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    SET_IMPL("fmi2SetReal", VT_FLOAT64, value[i])
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    SET_IMPL("fmi2SetInteger", VT_INT32, value[i])
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    SET_IMPL("fmi2SetBoolean", VT_BOOLEAN, value[i] ? 1.0 : 0.0)
}

static fmi2Status no_strings(fmi2Component c, const char *fn, const fmi2ValueReference vr[],
                             size_t nvr) {
    NULL_GUARD();
    if (nvr == 0) return fmi2OK;
    if (!vr)
        fmu_log_error(INST, "%s: valueReferences is NULL with %lu values", fn,
                      (unsigned long)nvr);
    else if (vr[0] < (fmi2ValueReference)N_VARS)
        fmu_log_error(INST, "%s: variable '%s' (vr %u) is of type %s, not String (this FMU has "
                            "no String variables)",
                      fn, VAR_TABLE[vr[0]].name, (unsigned)vr[0],
                      fmu_type_name(INST, VAR_TABLE[vr[0]].type));
    else
        fmu_log_error(INST, "%s: value reference %u does not exist", fn, (unsigned)vr[0]);
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)value;
    return no_strings(c, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return no_strings(c, "fmi2SetString", vr, nvr);
}

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    NULL_GUARD();
    return ST(fmu_get_fmu_state(INST, "fmi2GetFMUstate", (void **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    NULL_GUARD();
    return ST(fmu_set_fmu_state(INST, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    NULL_GUARD();
    return ST(fmu_free_fmu_state(INST, "fmi2FreeFMUstate", (void **)FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    NULL_GUARD();
    return ST(fmu_serialized_size(INST, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    NULL_GUARD();
    return ST(fmu_serialize(INST, "fmi2SerializeFMUstate", FMUstate,
                            (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    NULL_GUARD();
    return ST(fmu_deserialize(INST, "fmi2DeSerializeFMUstate",
                              (const unsigned char *)serializedState, size, (void **)FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi2GetDirectionalDerivative",
                              "providesDirectionalDerivative is false"));
}

/* ---- Model Exchange only ------------------------------------------------------------------ */
#define ME_ONLY(FN) return ST(fmu_unsupported(INST, FN, "Model Exchange only"))

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    NULL_GUARD();
    ME_ONLY("fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    (void)fmi2eventInfo;
    NULL_GUARD();
    ME_ONLY("fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    NULL_GUARD();
    ME_ONLY("fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    NULL_GUARD();
    ME_ONLY("fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    NULL_GUARD();
    ME_ONLY("fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    NULL_GUARD();
    ME_ONLY("fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives;
    (void)nx;
    NULL_GUARD();
    ME_ONLY("fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    (void)ni;
    NULL_GUARD();
    ME_ONLY("fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    NULL_GUARD();
    ME_ONLY("fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal;
    (void)nx;
    NULL_GUARD();
    ME_ONLY("fmi2GetNominalsOfContinuousStates");
}

/* ---- Co-Simulation ------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi2SetRealInputDerivatives",
                              "canInterpolateInputs is false"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi2GetRealOutputDerivatives",
                              "maxOutputDerivativeOrder is 0"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    bool ev = false, early = false;
    double last = 0.0;
    (void)noSetFMUStatePriorToCurrentPoint;
    NULL_GUARD();
    return ST(fmu_do_step(INST, "fmi2DoStep", currentCommunicationPoint, communicationStepSize,
                          &ev, &early, &last));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    NULL_GUARD();
    return ST(fmu_unsupported(INST, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending"));
}

/* FMI 2.0, section 2.1.3: "fmi2Discard is returned also if the slave is not able to return the
 * required status information" (a bad pointer is still an error). */
static fmi2Status no_status(fmi2Component c, const char *fn, fmi2StatusKind s, const void *value) {
    static const char *const kinds[] = {"fmi2DoStepStatus", "fmi2PendingStatus",
                                        "fmi2LastSuccessfulTime", "fmi2Terminated"};
    const char *kind = ((int)s >= 0 && (int)s < 4) ? kinds[(int)s] : "unknown";
    if (!value) {
        fmu_log_error(INST, "%s: value is NULL", fn);
        return fmi2Error;
    }
    fmu_log(INST, ST_DISCARD, "logStatusDiscard",
            "%s: status kind %d (%s) is not available from this FMU (fmi2DoStep never returns "
            "fmi2Pending or fmi2Discard; fmi2GetRealStatus gives fmi2LastSuccessfulTime, "
            "fmi2GetBooleanStatus gives fmi2Terminated)",
            fn, (int)s, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    NULL_GUARD();
    return no_status(c, "fmi2GetStatus", s, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    NULL_GUARD();
    if (s == fmi2LastSuccessfulTime && value) {
        *value = INST->s.time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus", s, value);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    NULL_GUARD();
    return no_status(c, "fmi2GetIntegerStatus", s, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    NULL_GUARD();
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus", s, value);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    NULL_GUARD();
    return no_status(c, "fmi2GetStringStatus", s, value);
}
