/* A model-exchange FMU (FMI 2.0 and, from the same library, FMI 3.0) for the tests: a drive
 * and a carriage of mass m on a spring and a damper, pushed by the drive's force (its gain
 * times the command voltage), against an end stop that throws it back with a coefficient of
 * restitution (a state event), and a brake that engages at a given time (a time event).
 *
 *   x' = v
 *   v' = (g u - c v - k x) / m,   c = damping, or brake_damping from brake_at_s on
 *   event indicator: stop_m - x; at the stop, v := -restitution * v and x := stop_m
 *
 * Written against the FMI 2.0 standard's function list (every function FMPy resolves), with
 * the standard's types spelled out so that it builds with nothing but a C compiler. */

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;

#define EXPORT __attribute__((visibility("default")))
#define GUID "{hil-test-end-stop-1}"

enum { MASS, DAMPING, STIFFNESS, STOP, RESTITUTION, BRAKE_AT, BRAKE_DAMPING, FORCE, POSITION, VELOCITY, DER_POSITION, DER_VELOCITY, STOP_DISTANCE, DRIVE_GAIN, N_VARIABLES };

typedef void (*fmi3LogMessageCallback)(void *, int, const char *, const char *);

typedef struct {
    double v[N_VARIABLES];
    double time;
    int braked;
    fmi2CallbackFunctions callbacks;
    fmi3LogMessageCallback log3;
    void *environment3;
    char name[64];
} Model;

static void log_error(Model *m, const char *message) {
    if (m->log3)
        m->log3(m->environment3, fmi2Error, "logStatusError", message);
    else if (m->callbacks.logger)
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, fmi2Error, "logStatusError", "%s", message);
}

static void start_values(Model *m) {
    m->v[MASS] = 2.0;
    m->v[DAMPING] = 1.5;
    m->v[STIFFNESS] = 50.0;
    m->v[STOP] = 1e9;
    m->v[RESTITUTION] = 0.5;
    m->v[BRAKE_AT] = 1e9;
    m->v[BRAKE_DAMPING] = 20.0;
    m->v[DRIVE_GAIN] = 1.0;
}

/* The event update both versions make: the brake at its time, the bounce at the stop. Returns
 * whether the continuous states changed; the next time event, if any, into *next. */
static int update_discrete_states(Model *m, int *next_defined, double *next) {
    int changed = 0;
    if (!m->braked && m->time >= m->v[BRAKE_AT]) m->braked = 1;
    if (m->v[POSITION] >= m->v[STOP] && m->v[VELOCITY] > 0) {
        m->v[POSITION] = m->v[STOP];
        m->v[VELOCITY] = -m->v[RESTITUTION] * m->v[VELOCITY];
        changed = 1;
    }
    *next_defined = !m->braked;
    *next = m->v[BRAKE_AT];
    return changed;
}

static double damping(const Model *m) { return m->braked ? m->v[BRAKE_DAMPING] : m->v[DAMPING]; }

static void derivatives(Model *m) {
    m->v[DER_POSITION] = m->v[VELOCITY];
    m->v[DER_VELOCITY] = (m->v[DRIVE_GAIN] * m->v[FORCE] - damping(m) * m->v[VELOCITY] - m->v[STIFFNESS] * m->v[POSITION]) / m->v[MASS];
    m->v[STOP_DISTANCE] = m->v[STOP] - m->v[POSITION];
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2ModelExchange || !guid || strcmp(guid, GUID) != 0) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->callbacks = *functions;
    strncpy(m->name, name ? name : "", sizeof(m->name) - 1);
    start_values(m);
    return m;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Model *)c)->time = start;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = c;
    if (!(m->v[MASS] > 0)) {
        log_error(m, "mass_kg must be positive");
        return fmi2Error;
    }
    derivatives(m);
    return fmi2OK;
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Model *m = c;
    derivatives(m);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) return fmi2Error;
        value[i] = m->v[vr[i]];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) return fmi2Error;
        m->v[vr[i]] = value[i];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) { (void)c; (void)vr; (void)value; return n ? fmi2Error : fmi2OK; }

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real df[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)df;
    return fmi2Error;
}

/* Model exchange. */
EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Model *m = c;
    memset(info, 0, sizeof(*info));
    info->valuesOfContinuousStatesChanged = update_discrete_states(m, &info->nextEventTimeDefined, &info->nextEventTime);
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enterEventMode, fmi2Boolean *terminate) {
    (void)c; (void)noSet;
    *enterEventMode = 0;
    *terminate = 0;
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->time = t; return fmi2OK; }
EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Model *m = c;
    if (n != 2) return fmi2Error;
    m->v[POSITION] = x[0];
    m->v[VELOCITY] = x[1];
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Model *m = c;
    if (n != 2) return fmi2Error;
    derivatives(m);
    dx[0] = m->v[DER_POSITION];
    dx[1] = m->v[DER_VELOCITY];
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    Model *m = c;
    if (n != 1) return fmi2Error;
    z[0] = m->v[STOP] - m->v[POSITION];
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Model *m = c;
    if (n != 2) return fmi2Error;
    x[0] = m->v[POSITION];
    x[1] = m->v[VELOCITY];
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c;
    for (size_t i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}

/* FMI 3.0: every function of fmi3Functions.h (FMPy resolves them all); model exchange runs,
 * the rest answers fmi3Error. */
typedef void *fmi3Instance;
typedef int fmi3Status;
typedef uint32_t fmi3ValueReference;
#define fmi3OK 0
#define fmi3Error 3
#define GUID3 "{hil-test-end-stop-3}"

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }
EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, bool on, size_t n, const char *const categories[]) { (void)c; (void)on; (void)n; (void)categories; return fmi3OK; }
EXPORT fmi3Instance fmi3InstantiateModelExchange(const char *name, const char *token, const char *resources, bool visible, bool logging, void *environment, fmi3LogMessageCallback log) {
    (void)resources; (void)visible; (void)logging;
    if (!token || strcmp(token, GUID3) != 0) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->log3 = log;
    m->environment3 = environment;
    strncpy(m->name, name ? name : "", sizeof(m->name) - 1);
    start_values(m);
    return m;
}
EXPORT fmi3Instance fmi3InstantiateCoSimulation(const char *a, const char *b, const char *c, bool d, bool e, bool f, bool g, const fmi3ValueReference h[], size_t i, void *j, fmi3LogMessageCallback k, void *l) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; (void)h; (void)i; (void)j; (void)k; (void)l;
    return NULL;
}
EXPORT fmi3Instance fmi3InstantiateScheduledExecution(const char *a, const char *b, const char *c, bool d, bool e, void *f, fmi3LogMessageCallback g, void *h, void *i, void *j) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; (void)h; (void)i; (void)j;
    return NULL;
}
EXPORT void fmi3FreeInstance(fmi3Instance c) { free(c); }
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, bool tolDefined, double tol, double start, bool stopDefined, double stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Model *)c)->time = start;
    return fmi3OK;
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return fmi2ExitInitializationMode(c); }
EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, double values[], size_t n) {
    if (n < nvr) return fmi3Error;
    return fmi2GetReal(c, vr, nvr, values);
}
EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const double values[], size_t n) {
    if (n < nvr) return fmi3Error;
    return fmi2SetReal(c, vr, nvr, values);
}

#define NONE_OF_TYPE(get, set, type) \
    EXPORT fmi3Status get(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, type values[], size_t n) { (void)c; (void)vr; (void)values; (void)n; return nvr ? fmi3Error : fmi3OK; } \
    EXPORT fmi3Status set(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const type values[], size_t n) { (void)c; (void)vr; (void)values; (void)n; return nvr ? fmi3Error : fmi3OK; }
NONE_OF_TYPE(fmi3GetFloat32, fmi3SetFloat32, float)
NONE_OF_TYPE(fmi3GetInt8, fmi3SetInt8, int8_t)
NONE_OF_TYPE(fmi3GetUInt8, fmi3SetUInt8, uint8_t)
NONE_OF_TYPE(fmi3GetInt16, fmi3SetInt16, int16_t)
NONE_OF_TYPE(fmi3GetUInt16, fmi3SetUInt16, uint16_t)
NONE_OF_TYPE(fmi3GetInt32, fmi3SetInt32, int32_t)
NONE_OF_TYPE(fmi3GetUInt32, fmi3SetUInt32, uint32_t)
NONE_OF_TYPE(fmi3GetInt64, fmi3SetInt64, int64_t)
NONE_OF_TYPE(fmi3GetUInt64, fmi3SetUInt64, uint64_t)
NONE_OF_TYPE(fmi3GetBoolean, fmi3SetBoolean, bool)
NONE_OF_TYPE(fmi3GetString, fmi3SetString, const char *)

EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[], const uint8_t *values[], size_t n) { (void)c; (void)vr; (void)sizes; (void)values; (void)n; return nvr ? fmi3Error : fmi3OK; }
EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[], const uint8_t *const values[], size_t n) { (void)c; (void)vr; (void)sizes; (void)values; (void)n; return nvr ? fmi3Error : fmi3OK; }
EXPORT fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, bool values[]) { (void)c; (void)vr; (void)values; return nvr ? fmi3Error : fmi3OK; }
EXPORT fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const bool values[]) { (void)c; (void)vr; (void)values; return nvr ? fmi3Error : fmi3OK; }

EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) { (void)c; (void)vr; (void)n; return fmi3Error; }
EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference d, size_t a[], fmi3ValueReference b[], size_t e[], int k[], size_t n) { (void)c; (void)d; (void)a; (void)b; (void)e; (void)k; (void)n; return fmi3Error; }
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance c, void **s) { (void)c; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3SetFMUState(fmi3Instance c, void *s) { (void)c; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance c, void **s) { (void)c; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, void *s, size_t *n) { (void)c; (void)s; (void)n; return fmi3Error; }
EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance c, void *s, uint8_t b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi3Error; }
EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const uint8_t b[], size_t n, void **s) { (void)c; (void)b; (void)n; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[], size_t nk, const double s[], size_t ns, double d[], size_t nd) { (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)d; (void)nd; return fmi3Error; }
EXPORT fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[], size_t nk, const double s[], size_t ns, double d[], size_t nd) { (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)d; (void)nd; return fmi3Error; }
EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, double i[], int q[]) { (void)c; (void)vr; (void)n; (void)i; (void)q; return fmi3Error; }
EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, uint64_t a[], uint64_t b[], int q[]) { (void)c; (void)vr; (void)n; (void)a; (void)b; (void)q; return fmi3Error; }
EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, double s[]) { (void)c; (void)vr; (void)n; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, uint64_t a[], uint64_t b[]) { (void)c; (void)vr; (void)n; (void)a; (void)b; return fmi3Error; }
EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const double i[]) { (void)c; (void)vr; (void)n; (void)i; return fmi3Error; }
EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const uint64_t a[], const uint64_t b[]) { (void)c; (void)vr; (void)n; (void)a; (void)b; return fmi3Error; }
EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const double s[]) { (void)c; (void)vr; (void)n; (void)s; return fmi3Error; }
EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const uint64_t a[], const uint64_t b[]) { (void)c; (void)vr; (void)n; (void)a; (void)b; return fmi3Error; }
EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, bool *needUpdate, bool *terminate, bool *nominalsChanged, bool *valuesChanged, bool *nextDefined, double *next) {
    int defined = 0;
    *valuesChanged = update_discrete_states(c, &defined, next);
    *nextDefined = defined;
    *needUpdate = false;
    *terminate = false;
    *nominalsChanged = false;
    return fmi3OK;
}
EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, bool noSet, bool *enterEventMode, bool *terminate) {
    (void)c; (void)noSet;
    *enterEventMode = false;
    *terminate = false;
    return fmi3OK;
}
EXPORT fmi3Status fmi3SetTime(fmi3Instance c, double t) { return fmi2SetTime(c, t); }
EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const double x[], size_t n) { return fmi2SetContinuousStates(c, x, n); }
EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, double dx[], size_t n) { return fmi2GetDerivatives(c, dx, n); }
EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, double z[], size_t n) { return fmi2GetEventIndicators(c, z, n); }
EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, double x[], size_t n) { return fmi2GetContinuousStates(c, x, n); }
EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, double x[], size_t n) { return fmi2GetNominalsOfContinuousStates(c, x, n); }
EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = 1; return fmi3OK; }
EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = 2; return fmi3OK; }
EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3Error; }
EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const int32_t orders[], double values[], size_t n) { (void)c; (void)vr; (void)nvr; (void)orders; (void)values; (void)n; return fmi3Error; }
EXPORT fmi3Status fmi3DoStep(fmi3Instance c, double t, double h, bool noSet, bool *event, bool *terminate, bool *early, double *last) { (void)c; (void)t; (void)h; (void)noSet; (void)event; (void)terminate; (void)early; (void)last; return fmi3Error; }
EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, double t) { (void)c; (void)clock; (void)t; return fmi3Error; }
