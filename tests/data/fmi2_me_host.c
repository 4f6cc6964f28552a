/*
 * A minimal FMI 2.0 Model Exchange host of our own (tests/test_model_exchange_host.py): it loads
 * an FMU's binary with dlopen(RTLD_NOW | RTLD_LOCAL), as a C importer would, and drives the
 * whole Model Exchange interface with its own fixed-step RK4:
 *   fmi2Instantiate(fmi2ModelExchange), fmi2SetupExperiment, fmi2SetReal (start values),
 *   fmi2EnterInitializationMode, fmi2ExitInitializationMode, the event iteration
 *   (fmi2NewDiscreteStates until no new discrete states are needed), fmi2EnterContinuousTimeMode,
 *   fmi2GetContinuousStates, fmi2GetNominalsOfContinuousStates, and at each step fmi2SetTime,
 *   fmi2SetContinuousStates, fmi2GetDerivatives (four times), fmi2GetEventIndicators,
 *   fmi2CompletedIntegratorStep; at a state event (an indicator changed sign over the step), a
 *   time event (the step is cut to end on it) or a step event: fmi2EnterEventMode, the event
 *   iteration, fmi2EnterContinuousTimeMode, the states read again. An input change scheduled
 *   with "at" is an external event: Event Mode, fmi2SetReal, the event iteration.
 * At the end fmi2GetReal of the printed variables, then fmi2SetReal of NaN to the first
 * scheduled input (which must be fmi2Error: counted apart, not as an error), fmi2Terminate,
 * fmi2FreeInstance.
 *
 * usage: fmi2_me_host BINARY RESOURCES_DIR GUID NX NZ STOP_TIME STEP [set VR VALUE]... [at TIME VR VALUE]...
 *                     [print VR]...
 * NX and NZ: numberOfContinuousStates and numberOfEventIndicators, from the modelDescription.
 * Compiled against the standard's fmi2FunctionTypes.h as fmpy ships it (fmpy/c-code).
 * Output: key=value lines. errors= counts the calls that returned fmi2Error or worse (the
 * final NaN call apart: nan_status=); exit status 0 means the host ran to the end.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h" /* the standard's, as fmpy ships them (fmpy/c-code) */

#define MAX_ARGS 64
#define MAX_X 32

static struct {
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
    fmi2SetupExperimentTYPE* SetupExperiment;
    fmi2EnterInitializationModeTYPE* EnterInit;
    fmi2ExitInitializationModeTYPE* ExitInit;
    fmi2TerminateTYPE* Terminate;
    fmi2EnterEventModeTYPE* EnterEventMode;
    fmi2EnterContinuousTimeModeTYPE* EnterContinuousTimeMode;
    fmi2GetRealTYPE* GetReal;
    fmi2SetRealTYPE* SetReal;
    fmi2NewDiscreteStatesTYPE* NewDiscreteStates;
    fmi2CompletedIntegratorStepTYPE* CompletedIntegratorStep;
    fmi2SetTimeTYPE* SetTime;
    fmi2SetContinuousStatesTYPE* SetContinuousStates;
    fmi2GetContinuousStatesTYPE* GetContinuousStates;
    fmi2GetDerivativesTYPE* GetDerivatives;
    fmi2GetEventIndicatorsTYPE* GetEventIndicators;
    fmi2GetNominalsOfContinuousStatesTYPE* GetNominals;
} api;

static int errors, calls, log_errors;

static void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    char buf[4096];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (status >= fmi2Error)
        log_errors++;
    printf("LOG instance=%s status=%d category=%s msg=%s\n", instance, (int)status, category, buf);
}

/* Every FMI call goes through here: its status counted, the first failures named. */
static fmi2Status check(fmi2Status status, const char* what, double t)
{
    calls++;
    if (status >= fmi2Error) {
        errors++;
        if (errors <= 5)
            printf("ERROR %s at t=%.17g status=%d\n", what, t, (int)status);
    }
    return status;
}

static void* need(void* lib, const char* name)
{
    void* f = dlsym(lib, name);
    if (!f) {
        printf("missing=%s\n", name);
        exit(3);
    }
    return f;
}

static fmi2Component c;
static size_t nx, nz;
static double x[MAX_X], k1[MAX_X], k2[MAX_X], k3[MAX_X], k4[MAX_X], xs[MAX_X], z_before[MAX_X], z_after[MAX_X];
static int state_events, time_events, step_events, input_events;
static int next_defined;
static double next_time;

static void derivatives_at(double t, const double* state, double* dx)
{
    check(api.SetTime(c, t), "fmi2SetTime", t);
    check(api.SetContinuousStates(c, state, nx), "fmi2SetContinuousStates", t);
    check(api.GetDerivatives(c, dx, nx), "fmi2GetDerivatives", t);
}

/* The event iteration; returns 1 if the FMU asks to terminate. */
static int iterate(double t)
{
    fmi2EventInfo info;
    int n = 0;
    do {
        memset(&info, 0, sizeof info);
        check(api.NewDiscreteStates(c, &info), "fmi2NewDiscreteStates", t);
        if (info.terminateSimulation)
            return 1;
    } while (info.newDiscreteStatesNeeded && ++n < 100);
    next_defined = info.nextEventTimeDefined;
    next_time = info.nextEventTime;
    return 0;
}

/* Event iteration at t and back to continuous time with fresh states and indicators. */
static int after_event(double t)
{
    if (iterate(t))
        return 1;
    check(api.EnterContinuousTimeMode(c), "fmi2EnterContinuousTimeMode", t);
    check(api.GetContinuousStates(c, x, nx), "fmi2GetContinuousStates", t);
    check(api.GetEventIndicators(c, z_before, nz), "fmi2GetEventIndicators", t);
    return 0;
}

int main(int argc, char** argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s BINARY RESOURCES GUID NX NZ STOP_TIME STEP [set VR VALUE]... [at TIME VR VALUE]... "
                        "[print VR]...\n", argv[0]);
        return 2;
    }
    nx = (size_t)atoi(argv[4]);
    nz = (size_t)atoi(argv[5]);
    double stop = atof(argv[6]), h = atof(argv[7]);
    if (nx > MAX_X || nz > MAX_X) {
        printf("too_many_states=%zu,%zu\n", nx, nz);
        return 2;
    }
    unsigned set_vr[MAX_ARGS], at_vr[MAX_ARGS], print_vr[MAX_ARGS];
    double set_value[MAX_ARGS], at_time[MAX_ARGS], at_value[MAX_ARGS];
    int n_set = 0, n_at = 0, n_print = 0;
    for (int i = 8; i < argc; i++) {
        if (!strcmp(argv[i], "set") && i + 2 < argc && n_set < MAX_ARGS) {
            set_vr[n_set] = (unsigned)atoi(argv[i + 1]);
            set_value[n_set++] = atof(argv[i + 2]);
            i += 2;
        } else if (!strcmp(argv[i], "at") && i + 3 < argc && n_at < MAX_ARGS) {
            at_time[n_at] = atof(argv[i + 1]);
            at_vr[n_at] = (unsigned)atoi(argv[i + 2]);
            at_value[n_at++] = atof(argv[i + 3]);
            i += 3;
        } else if (!strcmp(argv[i], "print") && i + 1 < argc && n_print < MAX_ARGS) {
            print_vr[n_print++] = (unsigned)atoi(argv[i + 1]);
            i += 1;
        } else {
            fprintf(stderr, "bad argument %s\n", argv[i]);
            return 2;
        }
    }
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("dlopen=%s\n", dlerror());
        return 3;
    }
    *(void**)&api.Instantiate = need(lib, "fmi2Instantiate");
    *(void**)&api.FreeInstance = need(lib, "fmi2FreeInstance");
    *(void**)&api.SetupExperiment = need(lib, "fmi2SetupExperiment");
    *(void**)&api.EnterInit = need(lib, "fmi2EnterInitializationMode");
    *(void**)&api.ExitInit = need(lib, "fmi2ExitInitializationMode");
    *(void**)&api.Terminate = need(lib, "fmi2Terminate");
    *(void**)&api.EnterEventMode = need(lib, "fmi2EnterEventMode");
    *(void**)&api.EnterContinuousTimeMode = need(lib, "fmi2EnterContinuousTimeMode");
    *(void**)&api.GetReal = need(lib, "fmi2GetReal");
    *(void**)&api.SetReal = need(lib, "fmi2SetReal");
    *(void**)&api.NewDiscreteStates = need(lib, "fmi2NewDiscreteStates");
    *(void**)&api.CompletedIntegratorStep = need(lib, "fmi2CompletedIntegratorStep");
    *(void**)&api.SetTime = need(lib, "fmi2SetTime");
    *(void**)&api.SetContinuousStates = need(lib, "fmi2SetContinuousStates");
    *(void**)&api.GetContinuousStates = need(lib, "fmi2GetContinuousStates");
    *(void**)&api.GetDerivatives = need(lib, "fmi2GetDerivatives");
    *(void**)&api.GetEventIndicators = need(lib, "fmi2GetEventIndicators");
    *(void**)&api.GetNominals = need(lib, "fmi2GetNominalsOfContinuousStates");

    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s", argv[2]);
    fmi2CallbackFunctions cb = {host_logger, calloc, free, NULL, NULL};
    c = api.Instantiate("me_host", fmi2ModelExchange, argv[3], uri, &cb, 0, 1);
    if (!c) {
        printf("instantiate=failed\n");
        return 4;
    }
    printf("instantiate=ok\n");
    double t = 0.0;
    check(api.SetupExperiment(c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment", t);
    for (int i = 0; i < n_set; i++)
        check(api.SetReal(c, &set_vr[i], 1, &set_value[i]), "fmi2SetReal", t);
    check(api.EnterInit(c), "fmi2EnterInitializationMode", t);
    check(api.ExitInit(c), "fmi2ExitInitializationMode", t);
    for (int i = 0; i < n_at; i++) /* the inputs' values at the start */
        if (at_time[i] <= 0.0)
            check(api.SetReal(c, &at_vr[i], 1, &at_value[i]), "fmi2SetReal", t);
    if (after_event(t)) {
        printf("terminated_at=%.17g\n", t);
        return 5;
    }
    double nominal[MAX_X];
    check(api.GetNominals(c, nominal, nx), "fmi2GetNominalsOfContinuousStates", t);
    for (size_t i = 0; i < nx; i++)
        printf("nominal[%zu]=%.17g\n", i, nominal[i]);
    long steps = 0;
    int terminated = 0;
    while (t < stop - 1e-12 * stop && !terminated) {
        double t_next = t + h > stop ? stop : t + h;
        int time_event = 0;
        if (next_defined && next_time > t && next_time < t_next) {
            t_next = next_time;
            time_event = 1;
        }
        for (int i = 0; i < n_at; i++) /* an input change ends a step too */
            if (at_time[i] > t + 1e-12 && at_time[i] < t_next - 1e-12)
                t_next = at_time[i];
        double dt = t_next - t;
        derivatives_at(t, x, k1);
        for (size_t i = 0; i < nx; i++) xs[i] = x[i] + 0.5 * dt * k1[i];
        derivatives_at(t + 0.5 * dt, xs, k2);
        for (size_t i = 0; i < nx; i++) xs[i] = x[i] + 0.5 * dt * k2[i];
        derivatives_at(t + 0.5 * dt, xs, k3);
        for (size_t i = 0; i < nx; i++) xs[i] = x[i] + dt * k3[i];
        derivatives_at(t_next, xs, k4);
        for (size_t i = 0; i < nx; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        t = t_next;
        steps++;
        check(api.SetTime(c, t), "fmi2SetTime", t);
        check(api.SetContinuousStates(c, x, nx), "fmi2SetContinuousStates", t);
        check(api.GetEventIndicators(c, z_after, nz), "fmi2GetEventIndicators", t);
        int state_event = 0;
        for (size_t i = 0; i < nz; i++) /* a crossing, or reaching zero; leaving zero is none */
            if (z_before[i] * z_after[i] < 0.0 || (z_before[i] != 0.0 && z_after[i] == 0.0))
                state_event = 1;
        memcpy(z_before, z_after, sizeof z_before);
        fmi2Boolean step_event = 0, terminate = 0;
        check(api.CompletedIntegratorStep(c, 1, &step_event, &terminate), "fmi2CompletedIntegratorStep", t);
        if (terminate)
            break;
        int input_event = 0;
        for (int i = 0; i < n_at; i++)
            if (fabs(at_time[i] - t) <= 1e-12 && at_time[i] > 0.0)
                input_event = 1;
        if (state_event || time_event || step_event || input_event) {
            state_events += state_event;
            time_events += time_event;
            step_events += step_event != 0;
            input_events += input_event;
            check(api.EnterEventMode(c), "fmi2EnterEventMode", t);
            for (int i = 0; i < n_at; i++)
                if (fabs(at_time[i] - t) <= 1e-12 && at_time[i] > 0.0)
                    check(api.SetReal(c, &at_vr[i], 1, &at_value[i]), "fmi2SetReal", t);
            terminated = after_event(t);
        }
    }
    printf("t=%.17g\nsteps=%ld\nstate_events=%d\ntime_events=%d\nstep_events=%d\ninput_events=%d\n", t, steps,
           state_events, time_events, step_events, input_events);
    for (size_t i = 0; i < nx; i++)
        printf("x[%zu]=%.17g\n", i, x[i]);
    for (int i = 0; i < n_print; i++) {
        double value = NAN;
        check(api.GetReal(c, &print_vr[i], 1, &value), "fmi2GetReal", t);
        printf("vr%u=%.17g\n", print_vr[i], value);
    }
    printf("calls=%d\nerrors=%d\nlog_errors=%d\n", calls, errors, log_errors);
    if (n_at > 0) { /* bad input: fmi2Error with a log line, not a crash */
        double nan_value = NAN;
        check(api.EnterEventMode(c), "fmi2EnterEventMode", t);
        fmi2Status status = api.SetReal(c, &at_vr[0], 1, &nan_value);
        printf("nan_status=%d\nnan_log_errors=%d\n", (int)status, log_errors);
    }
    printf("terminate=%d\n", (int)api.Terminate(c));
    api.FreeInstance(c);
    printf("done\n");
    return 0;
}
