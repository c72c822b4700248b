/* A model-exchange FMU (FMI 2.0) for the tests: a carriage of mass m on a spring and a damper,
 * pushed by an input force, against an end stop that throws it back with a coefficient of
 * restitution (a state event), and a brake that engages at a given time (a time event).
 *
 *   x' = v
 *   v' = (F - c v - k x) / m,   c = damping, or brake_damping from brake_at_s on
 *   event indicator: stop_m - x; at the stop, v := -restitution * v and x := stop_m
 *
 * Written against the FMI 2.0 standard's function list (every function FMPy resolves), with
 * the standard's types spelled out so that it builds with nothing but a C compiler. */

#include <math.h>
#include <stddef.h>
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

enum { MASS, DAMPING, STIFFNESS, STOP, RESTITUTION, BRAKE_AT, BRAKE_DAMPING, FORCE, POSITION, VELOCITY, DER_POSITION, DER_VELOCITY, N_VARIABLES };

typedef struct {
    double v[N_VARIABLES];
    double time;
    int braked;
    fmi2CallbackFunctions callbacks;
    char name[64];
} Model;

static void log_error(Model *m, const char *message) {
    if (m->callbacks.logger)
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, fmi2Error, "logStatusError", "%s", message);
}

static double damping(const Model *m) { return m->braked ? m->v[BRAKE_DAMPING] : m->v[DAMPING]; }

static void derivatives(Model *m) {
    m->v[DER_POSITION] = m->v[VELOCITY];
    m->v[DER_VELOCITY] = (m->v[FORCE] - damping(m) * m->v[VELOCITY] - m->v[STIFFNESS] * m->v[POSITION]) / m->v[MASS];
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
    m->v[MASS] = 2.0;
    m->v[DAMPING] = 1.5;
    m->v[STIFFNESS] = 50.0;
    m->v[STOP] = 1e9;
    m->v[RESTITUTION] = 0.5;
    m->v[BRAKE_AT] = 1e9;
    m->v[BRAKE_DAMPING] = 20.0;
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
    if (!m->braked && m->time >= m->v[BRAKE_AT]) m->braked = 1;
    if (m->v[POSITION] >= m->v[STOP] && m->v[VELOCITY] > 0) {
        m->v[POSITION] = m->v[STOP];
        m->v[VELOCITY] = -m->v[RESTITUTION] * m->v[VELOCITY];
        info->valuesOfContinuousStatesChanged = 1;
    }
    if (!m->braked) {
        info->nextEventTimeDefined = 1;
        info->nextEventTime = m->v[BRAKE_AT];
    }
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
