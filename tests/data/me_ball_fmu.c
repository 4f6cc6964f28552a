/*
 * A falling, bouncing ball as an FMI 2.0 Model Exchange FMU: the test fixture of the master's
 * Model Exchange stepping (orchestrator/core/model_exchange.py), independent of our plant and
 * of our native layer, with answers known in closed form (tests/orchestrator/test_model_exchange.py).
 *
 *   der(h) = v,  der(v) = -g + a_in          (h in m, v in m/s, g and a_in in m/s^2)
 *
 * Three kinds of event, each counted in an output so that a test sees it was handled:
 *   - state event: the indicator h/h_nominal crosses zero downwards -> v := -e v (bounces);
 *   - time event at t_kick (s, if > 0), announced through nextEventTime -> v := v + dv (kicks);
 *   - step event: fmi2CompletedIntegratorStep asks for event mode at the first completed step
 *     at or after t_step_event (s, if > 0) -> step_events := step_events + 1.
 * A NaN or infinite a_in is fmi2Error with a log line naming it.
 *
 * Value references: see me_ball_modelDescription.xml (the same numbers as VR_* below).
 * Built by the test session with the system's or the ziglang package's C compiler against the
 * FMI 2.0 headers that fmpy ships (fmpy/c-code).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_A_IN, VR_T_KICK, VR_DV, VR_BOUNCES, VR_T_STEP_EVENT,
       VR_STEP_EVENTS, VR_KICKS, VR_COUNT };

#define H_NOMINAL 1.0 /* m: scales the event indicator to about one */
#define TIME_EPS 1e-12 /* s: a time event is due at t >= t_kick - TIME_EPS */

typedef enum { INSTANTIATED, INITIALIZATION, EVENT, CONTINUOUS, TERMINATED } Mode;

typedef struct {
    double r[VR_COUNT];
    double time;
    Mode mode;
    int kicked, step_event_done, step_event_pending;
    fmi2CallbackFunctions cb;
    char name[128];
} Ball;

static void say(Ball* b, fmi2Status status, const char* message)
{
    if (b->cb.logger)
        b->cb.logger(b->cb.componentEnvironment, b->name, status, status == fmi2OK ? "logAll" : "logStatusError", "%s",
                     message);
}

static void derivatives(const Ball* b, double* dh, double* dv)
{
    *dh = b->r[VR_V];
    *dv = -b->r[VR_G] + b->r[VR_A_IN];
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)resources; (void)visible; (void)loggingOn;
    if (type != fmi2ModelExchange || strcmp(guid, "{8c4e810f-3df3-4a00-8276-176fa3c9f000}") != 0)
        return NULL;
    Ball* b = calloc(1, sizeof *b);
    if (!b)
        return NULL;
    if (cb)
        b->cb = *cb;
    snprintf(b->name, sizeof b->name, "%s", name ? name : "ball");
    b->r[VR_H] = 1.0;
    b->r[VR_G] = 9.81;
    b->r[VR_E] = 0.7;
    b->mode = INSTANTIATED;
    return b;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef,
                               fmi2Real stop)
{
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Ball*)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((Ball*)c)->mode = INITIALIZATION; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Ball*)c)->mode = EVENT; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { ((Ball*)c)->mode = TERMINATED; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    Ball* b = c;
    fmi2CallbackFunctions cb = b->cb;
    char name[128];
    memcpy(name, b->name, sizeof name);
    memset(b, 0, sizeof *b);
    b->cb = cb;
    memcpy(b->name, name, sizeof name);
    b->r[VR_H] = 1.0;
    b->r[VR_G] = 9.81;
    b->r[VR_E] = 0.7;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    Ball* b = c;
    double dh, dv;
    derivatives(b, &dh, &dv);
    b->r[VR_DER_H] = dh;
    b->r[VR_DER_V] = dv;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= VR_COUNT)
            return fmi2Error;
        value[i] = b->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    Ball* b = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= VR_COUNT)
            return fmi2Error;
        if (vr[i] == VR_A_IN && !isfinite(value[i])) {
            char text[96];
            snprintf(text, sizeof text, "a_in = %g m/s2 is not a finite number", value[i]);
            say(b, fmi2Error, text);
            return fmi2Error;
        }
        b->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }

/* No FMU state, no directional derivatives (the modelDescription says so). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s)
{ (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{ (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error; }

fmi2Status fmi2EnterEventMode(fmi2Component c) { ((Ball*)c)->mode = EVENT; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info)
{
    Ball* b = c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (b->r[VR_H] <= 0.0 && b->r[VR_V] < 0.0) {
        b->r[VR_H] = 0.0;
        b->r[VR_V] = -b->r[VR_E] * b->r[VR_V];
        b->r[VR_BOUNCES] += 1.0;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (b->r[VR_T_KICK] > 0.0 && !b->kicked && b->time >= b->r[VR_T_KICK] - TIME_EPS) {
        b->r[VR_V] += b->r[VR_DV];
        b->r[VR_KICKS] += 1.0;
        b->kicked = 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (b->step_event_pending) {
        b->r[VR_STEP_EVENTS] += 1.0;
        b->step_event_pending = 0;
        b->step_event_done = 1;
    }
    info->nextEventTimeDefined = b->r[VR_T_KICK] > 0.0 && !b->kicked;
    info->nextEventTime = info->nextEventTimeDefined ? b->r[VR_T_KICK] : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((Ball*)c)->mode = CONTINUOUS; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean* enterEventMode,
                                       fmi2Boolean* terminate)
{
    Ball* b = c;
    (void)noSetPrior;
    *terminate = fmi2False;
    *enterEventMode = fmi2False;
    if (b->r[VR_T_STEP_EVENT] > 0.0 && !b->step_event_done && !b->step_event_pending
        && b->time >= b->r[VR_T_STEP_EVENT]) {
        b->step_event_pending = 1;
        *enterEventMode = fmi2True;
    }
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ((Ball*)c)->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Ball* b = c;
    if (nx != 2)
        return fmi2Error;
    b->r[VR_H] = x[0];
    b->r[VR_V] = x[1];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    if (nx != 2)
        return fmi2Error;
    derivatives(c, &dx[0], &dx[1]);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{
    if (nz != 1)
        return fmi2Error;
    z[0] = ((Ball*)c)->r[VR_H] / H_NOMINAL;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Ball* b = c;
    if (nx != 2)
        return fmi2Error;
    x[0] = b->r[VR_H];
    x[1] = b->r[VR_V];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)c;
    if (nx != 2)
        return fmi2Error;
    x[0] = H_NOMINAL;
    x[1] = 1.0;
    return fmi2OK;
}
