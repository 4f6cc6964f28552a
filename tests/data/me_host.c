/*
 * A minimal Model Exchange host of our own, FMI 2.0 or (compiled with -DME_HOST_FMI3) FMI 3.0
 * (tests/test_model_exchange_host.py): it loads an FMU's binary with dlopen(RTLD_NOW |
 * RTLD_LOCAL), as a C importer would, and drives the whole Model Exchange interface with its own
 * fixed-step RK4 (FMI 3.0's names in brackets):
 *   fmi2Instantiate(fmi2ModelExchange) [fmi3InstantiateModelExchange], fmi2SetupExperiment,
 *   fmi2SetReal [fmi3SetFloat64] (start values), fmi2EnterInitializationMode,
 *   fmi2ExitInitializationMode, the event iteration (fmi2NewDiscreteStates
 *   [fmi3UpdateDiscreteStates] until no new discrete states are needed),
 *   fmi2EnterContinuousTimeMode, fmi2GetContinuousStates, fmi2GetNominalsOfContinuousStates, and
 *   at each step fmi2SetTime, fmi2SetContinuousStates, fmi2GetDerivatives
 *   [fmi3GetContinuousStateDerivatives] (four times), fmi2GetEventIndicators,
 *   fmi2CompletedIntegratorStep; at a state event (an indicator crossed or reached zero over the
 *   step), a time event (the step is cut to end on it) or a step event: fmi2EnterEventMode, the
 *   event iteration, fmi2EnterContinuousTimeMode, the states read again. An input change
 *   scheduled with "at" is an external event: Event Mode, the set, the event iteration.
 * At the end fmi2GetReal [fmi3GetFloat64] of the printed variables, then the set of NaN to the
 * first scheduled input in Event Mode (which must be refused with Error: counted apart, not as
 * an error), fmi2Terminate, fmi2FreeInstance.
 *
 * usage: me_host BINARY RESOURCES_DIR TOKEN NX NZ STOP_TIME STEP [set VR VALUE]... [at TIME VR VALUE]...
 *                [print VR]...
 * TOKEN: the guid (FMI 2.0) or instantiationToken (FMI 3.0); NX and NZ: the numbers of
 * continuous states and event indicators, from the modelDescription.
 * Compiled against the standard's headers as fmpy ships them (fmpy/c-code).
 * Output: key=value lines. errors= counts the calls that returned Error or worse (the final NaN
 * call apart: nan_status=); exit status 0 means the host ran to the end.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int errors, calls, log_errors;

static void count_log(int status, const char* instance, const char* category, const char* message)
{
    if (status >= 3) /* Error, Fatal in both versions */
        log_errors++;
    printf("LOG instance=%s status=%d category=%s msg=%s\n", instance, status, category, message);
}

/* Every FMI call goes through here: its status counted, the first failures named. */
static int check(int status, const char* what, double t)
{
    calls++;
    if (status >= 3) {
        errors++;
        if (errors <= 5)
            printf("ERROR %s at t=%.17g status=%d\n", what, t, status);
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

/* The version's calls behind one set of names: FMI_<what> returns the call's status as an int. */
typedef struct {
    int need_update, terminate, next_defined;
    double next_time;
} EventInfo;

#ifndef ME_HOST_FMI3
#include "fmi2FunctionTypes.h"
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
static fmi2Component c;

static void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    char buf[4096];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    count_log((int)status, instance, category, buf);
}

static void load(void* lib)
{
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
}

static fmi2CallbackFunctions callbacks = {host_logger, calloc, free, NULL, NULL};

static int instantiate(const char* token, const char* resources)
{
    static char uri[4200];
    snprintf(uri, sizeof uri, "file://%s", resources);
    c = api.Instantiate("me_host", fmi2ModelExchange, token, uri, &callbacks, 0, 1);
    return c != NULL;
}

static int enter_initialization(double stop)
{
    int status = check(api.SetupExperiment(c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment", 0.0);
    return status > 1 ? status : (int)api.EnterInit(c);
}

static int update_discrete(EventInfo* e)
{
    fmi2EventInfo info;
    memset(&info, 0, sizeof info);
    int status = (int)api.NewDiscreteStates(c, &info);
    e->need_update = info.newDiscreteStatesNeeded;
    e->terminate = info.terminateSimulation;
    e->next_defined = info.nextEventTimeDefined;
    e->next_time = info.nextEventTime;
    return status;
}

static int completed_step(int* enter_event, int* terminate)
{
    fmi2Boolean event = 0, stop = 0;
    int status = (int)api.CompletedIntegratorStep(c, 1, &event, &stop);
    *enter_event = event != 0;
    *terminate = stop != 0;
    return status;
}

#define FMI_get_real(vr, v) ((int)api.GetReal(c, vr, 1, v))
#define FMI_set_real(vr, v) ((int)api.SetReal(c, vr, 1, v))
#define SET_NAME "fmi2SetReal"
#define DERIVATIVES_NAME "fmi2GetDerivatives"
#define UPDATE_NAME "fmi2NewDiscreteStates"
#else
#include "fmi3FunctionTypes.h"
static struct {
    fmi3InstantiateModelExchangeTYPE* Instantiate;
    fmi3FreeInstanceTYPE* FreeInstance;
    fmi3EnterInitializationModeTYPE* EnterInit;
    fmi3ExitInitializationModeTYPE* ExitInit;
    fmi3TerminateTYPE* Terminate;
    fmi3EnterEventModeTYPE* EnterEventMode;
    fmi3EnterContinuousTimeModeTYPE* EnterContinuousTimeMode;
    fmi3GetFloat64TYPE* GetReal;
    fmi3SetFloat64TYPE* SetReal;
    fmi3UpdateDiscreteStatesTYPE* UpdateDiscreteStates;
    fmi3CompletedIntegratorStepTYPE* CompletedIntegratorStep;
    fmi3SetTimeTYPE* SetTime;
    fmi3SetContinuousStatesTYPE* SetContinuousStates;
    fmi3GetContinuousStatesTYPE* GetContinuousStates;
    fmi3GetContinuousStateDerivativesTYPE* GetDerivatives;
    fmi3GetEventIndicatorsTYPE* GetEventIndicators;
    fmi3GetNominalsOfContinuousStatesTYPE* GetNominals;
} api;
static fmi3Instance c;

static void host_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    count_log((int)status, "me_host", category, message);
}

static void load(void* lib)
{
    *(void**)&api.Instantiate = need(lib, "fmi3InstantiateModelExchange");
    *(void**)&api.FreeInstance = need(lib, "fmi3FreeInstance");
    *(void**)&api.EnterInit = need(lib, "fmi3EnterInitializationMode");
    *(void**)&api.ExitInit = need(lib, "fmi3ExitInitializationMode");
    *(void**)&api.Terminate = need(lib, "fmi3Terminate");
    *(void**)&api.EnterEventMode = need(lib, "fmi3EnterEventMode");
    *(void**)&api.EnterContinuousTimeMode = need(lib, "fmi3EnterContinuousTimeMode");
    *(void**)&api.GetReal = need(lib, "fmi3GetFloat64");
    *(void**)&api.SetReal = need(lib, "fmi3SetFloat64");
    *(void**)&api.UpdateDiscreteStates = need(lib, "fmi3UpdateDiscreteStates");
    *(void**)&api.CompletedIntegratorStep = need(lib, "fmi3CompletedIntegratorStep");
    *(void**)&api.SetTime = need(lib, "fmi3SetTime");
    *(void**)&api.SetContinuousStates = need(lib, "fmi3SetContinuousStates");
    *(void**)&api.GetContinuousStates = need(lib, "fmi3GetContinuousStates");
    *(void**)&api.GetDerivatives = need(lib, "fmi3GetContinuousStateDerivatives");
    *(void**)&api.GetEventIndicators = need(lib, "fmi3GetEventIndicators");
    *(void**)&api.GetNominals = need(lib, "fmi3GetNominalsOfContinuousStates");
}

static int instantiate(const char* token, const char* resources)
{
    static char path[4200];
    snprintf(path, sizeof path, "%s/", resources); /* FMI 3.0: a path, ending in a separator */
    c = api.Instantiate("me_host", token, path, 0, 1, NULL, host_logger);
    return c != NULL;
}

static int enter_initialization(double stop) { return (int)api.EnterInit(c, 0, 0.0, 0.0, 1, stop); }

static int update_discrete(EventInfo* e)
{
    fmi3Boolean need_update = 0, terminate = 0, nominals = 0, values = 0, next_defined = 0;
    double next_time = 0.0;
    int status = (int)api.UpdateDiscreteStates(c, &need_update, &terminate, &nominals, &values, &next_defined, &next_time);
    e->need_update = need_update;
    e->terminate = terminate;
    e->next_defined = next_defined;
    e->next_time = next_time;
    return status;
}

static int completed_step(int* enter_event, int* terminate)
{
    fmi3Boolean event = 0, stop = 0;
    int status = (int)api.CompletedIntegratorStep(c, 1, &event, &stop);
    *enter_event = event;
    *terminate = stop;
    return status;
}

#define FMI_get_real(vr, v) ((int)api.GetReal(c, vr, 1, v, 1))
#define FMI_set_real(vr, v) ((int)api.SetReal(c, vr, 1, v, 1))
#define SET_NAME "fmi3SetFloat64"
#define DERIVATIVES_NAME "fmi3GetContinuousStateDerivatives"
#define UPDATE_NAME "fmi3UpdateDiscreteStates"
#endif
/* the calls whose arguments are the same in both versions (the api tables share their names) */
#define FMI_exit_initialization() ((int)api.ExitInit(c))
#define FMI_enter_event_mode() ((int)api.EnterEventMode(c))
#define FMI_enter_continuous() ((int)api.EnterContinuousTimeMode(c))
#define FMI_terminate() ((int)api.Terminate(c))
#define FMI_free() api.FreeInstance(c)
#define FMI_set_time(t) ((int)api.SetTime(c, t))
#define FMI_set_states(x, n) ((int)api.SetContinuousStates(c, x, n))
#define FMI_get_states(x, n) ((int)api.GetContinuousStates(c, x, n))
#define FMI_get_derivatives(x, n) ((int)api.GetDerivatives(c, x, n))
#define FMI_get_indicators(z, n) ((int)api.GetEventIndicators(c, z, n))
#define FMI_get_nominals(x, n) ((int)api.GetNominals(c, x, n))

#define MAX_ARGS 64
#define MAX_X 32

static size_t nx, nz;
static double x[MAX_X], k1[MAX_X], k2[MAX_X], k3[MAX_X], k4[MAX_X], xs[MAX_X], z_before[MAX_X], z_after[MAX_X];
static int state_events, time_events, step_events, input_events;
static int next_defined;
static double next_time;

static void derivatives_at(double t, const double* state, double* dx)
{
    check(FMI_set_time(t), "SetTime", t);
    check(FMI_set_states(state, nx), "SetContinuousStates", t);
    check(FMI_get_derivatives(dx, nx), DERIVATIVES_NAME, t);
}

/* The event iteration; returns 1 if the FMU asks to terminate. */
static int iterate(double t)
{
    EventInfo info;
    int n = 0;
    do {
        check(update_discrete(&info), UPDATE_NAME, t);
        if (info.terminate)
            return 1;
    } while (info.need_update && ++n < 100);
    next_defined = info.next_defined;
    next_time = info.next_time;
    return 0;
}

/* Event iteration at t and back to continuous time with fresh states and indicators. */
static int after_event(double t)
{
    if (iterate(t))
        return 1;
    check(FMI_enter_continuous(), "EnterContinuousTimeMode", t);
    check(FMI_get_states(x, nx), "GetContinuousStates", t);
    check(FMI_get_indicators(z_before, nz), "GetEventIndicators", t);
    return 0;
}

int main(int argc, char** argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s BINARY RESOURCES TOKEN NX NZ STOP_TIME STEP [set VR VALUE]... [at TIME VR VALUE]... "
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
    load(lib);
    if (!instantiate(argv[3], argv[2])) {
        printf("instantiate=failed\n");
        return 4;
    }
    printf("instantiate=ok\n");
    double t = 0.0;
    for (int i = 0; i < n_set; i++)
        check(FMI_set_real(&set_vr[i], &set_value[i]), SET_NAME, t);
    check(enter_initialization(stop), "EnterInitializationMode", t);
    check(FMI_exit_initialization(), "ExitInitializationMode", t);
    for (int i = 0; i < n_at; i++) /* the inputs' values at the start */
        if (at_time[i] <= 0.0)
            check(FMI_set_real(&at_vr[i], &at_value[i]), SET_NAME, t);
    if (after_event(t)) {
        printf("terminated_at=%.17g\n", t);
        return 5;
    }
    double nominal[MAX_X];
    check(FMI_get_nominals(nominal, nx), "GetNominalsOfContinuousStates", t);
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
        check(FMI_set_time(t), "SetTime", t);
        check(FMI_set_states(x, nx), "SetContinuousStates", t);
        check(FMI_get_indicators(z_after, nz), "GetEventIndicators", t);
        int state_event = 0;
        for (size_t i = 0; i < nz; i++) /* a crossing, or reaching zero; leaving zero is none */
            if (z_before[i] * z_after[i] < 0.0 || (z_before[i] != 0.0 && z_after[i] == 0.0))
                state_event = 1;
        memcpy(z_before, z_after, sizeof z_before);
        int step_event = 0, terminate = 0;
        check(completed_step(&step_event, &terminate), "CompletedIntegratorStep", t);
        if (terminate)
            break;
        int input_event = 0;
        for (int i = 0; i < n_at; i++)
            if (fabs(at_time[i] - t) <= 1e-12 && at_time[i] > 0.0)
                input_event = 1;
        if (state_event || time_event || step_event || input_event) {
            state_events += state_event;
            time_events += time_event;
            step_events += step_event;
            input_events += input_event;
            check(FMI_enter_event_mode(), "EnterEventMode", t);
            for (int i = 0; i < n_at; i++)
                if (fabs(at_time[i] - t) <= 1e-12 && at_time[i] > 0.0)
                    check(FMI_set_real(&at_vr[i], &at_value[i]), SET_NAME, t);
            terminated = after_event(t);
        }
    }
    printf("t=%.17g\nsteps=%ld\nstate_events=%d\ntime_events=%d\nstep_events=%d\ninput_events=%d\n", t, steps,
           state_events, time_events, step_events, input_events);
    for (size_t i = 0; i < nx; i++)
        printf("x[%zu]=%.17g\n", i, x[i]);
    for (int i = 0; i < n_print; i++) {
        double value = NAN;
        check(FMI_get_real(&print_vr[i], &value), "GetReal", t);
        printf("vr%u=%.17g\n", print_vr[i], value);
    }
    printf("calls=%d\nerrors=%d\nlog_errors=%d\n", calls, errors, log_errors);
    if (n_at > 0) { /* bad input: an Error with a log line, not a crash */
        double nan_value = NAN;
        check(FMI_enter_event_mode(), "EnterEventMode", t);
        int status = FMI_set_real(&at_vr[0], &nan_value);
        printf("nan_status=%d\nnan_log_errors=%d\n", status, log_errors);
    }
    printf("terminate=%d\n", FMI_terminate());
    FMI_free();
    printf("done\n");
    return 0;
}
