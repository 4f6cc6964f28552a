/*
 * The bouncing ball of me_ball_model.h as an FMI 3.0 Model Exchange FMU (MeBall3): the Model
 * Exchange entry points and what they need, on the FMI 3.0 headers that fmpy ships
 * (fmpy/c-code). Every other function of fmi3Functions.h (a host may look each up) is a stub
 * returning fmi3Error, which tests/me_ball_fixture.py writes from the standard's
 * fmi3FunctionTypes.h at build time and compiles with this file.
 */
#include "fmi3Functions.h"
#include "me_ball_model.h"

#define TOKEN "{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
#define VR_TIME 999

typedef struct {
    Ball ball;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Instance;

static fmi3Status refuse(Instance* m)
{
    if (m->log)
        m->log(m->environment, fmi3Error, "logStatusError", m->ball.message);
    return fmi3Error;
}

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    (void)c; (void)on; (void)n; (void)categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback log)
{
    (void)resources; (void)visible; (void)loggingOn;
    if (!token || strcmp(token, TOKEN) != 0)
        return NULL;
    Instance* m = calloc(1, sizeof *m);
    if (!m)
        return NULL;
    m->environment = environment;
    m->log = log;
    snprintf(m->ball.name, sizeof m->ball.name, "%s", name ? name : "ball");
    ball_defaults(&m->ball);
    return m;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop)
{
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Instance*)c)->ball.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { ball_defaults(&((Instance*)c)->ball); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[], size_t n)
{
    Instance* m = c;
    if (n != nvr)
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_TIME)
            values[i] = m->ball.time;
        else if (ball_get(&m->ball, vr[i], &values[i]))
            return refuse(m);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t n)
{
    if (n != nvr)
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] == VR_TIME || ball_set(&((Instance*)c)->ball, vr[i], values[i]))
            return refuse(c);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* needUpdate, fmi3Boolean* terminate,
                                    fmi3Boolean* nominalsChanged, fmi3Boolean* valuesChanged,
                                    fmi3Boolean* nextDefined, fmi3Float64* nextTime)
{
    int changed, next_defined;
    double next_time;
    ball_event_update(&((Instance*)c)->ball, &changed, &next_defined, &next_time);
    *needUpdate = fmi3False;
    *terminate = fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = changed ? fmi3True : fmi3False;
    *nextDefined = next_defined ? fmi3True : fmi3False;
    *nextTime = next_time;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior, fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminate)
{
    (void)noSetPrior;
    *terminate = fmi3False;
    *enterEventMode = ball_completed_step(&((Instance*)c)->ball) ? fmi3True : fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    ((Instance*)c)->ball.time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{
    if (nx != 2)
        return fmi3Error;
    ball_set_states(&((Instance*)c)->ball, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
{
    if (nx != 2)
        return fmi3Error;
    if (ball_refuses_derivatives(&((Instance*)c)->ball))
        return refuse(c);
    ball_derivatives(&((Instance*)c)->ball, dx);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz)
{
    if (nz != 1)
        return fmi3Error;
    z[0] = ball_indicator(&((Instance*)c)->ball);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    if (nx != 2)
        return fmi3Error;
    ball_get_states(&((Instance*)c)->ball, x);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    (void)c;
    if (nx != 2)
        return fmi3Error;
    x[0] = H_NOMINAL;
    x[1] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n)
{
    (void)c;
    *n = 1;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n)
{
    (void)c;
    *n = 2;
    return fmi3OK;
}
