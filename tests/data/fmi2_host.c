/*
 * Minimal FMI 2.0 co-simulation host used by tests/test_native_shim.py.
 *
 * usage: fmi2_host SPEC [SPEC ...]
 *   SPEC = <binary.so> <resources_dir> <guid> <k> <u> <nsteps> <dt>
 *
 * Every FMU binary is dlopen'ed with RTLD_NOW|RTLD_LOCAL (like a C/C++
 * importer would), instantiated, set up, initialised; then all instances are
 * stepped in lock-step with input u (value reference 0) and parameter k
 * (value reference 2, set before initialisation); y (value reference 1) is
 * printed.  If a doStep returns fmi2Error or worse, fmi2Reset is called and
 * the instance is re-initialised with u=0 and stepped once to prove it is
 * still usable.  HOST_FINALIZE_PYTHON_AFTER_INIT=1 makes the host finalize the Python
 * interpreter after initialisation.  All output is "key=value" lines; exit code 0 means the host
 * itself ran to completion (statuses are printed, not judged).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_types.h"

typedef fmi2Component (*fInstantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*,
                                      fmi2Boolean, fmi2Boolean);
typedef void (*fFreeInstance)(fmi2Component);
typedef fmi2Status (*fSetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*fComp)(fmi2Component);
typedef fmi2Status (*fGetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fSetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
typedef fmi2Status (*fDoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef const char* (*fGetVersion)(void);

typedef struct {
    int index;
    void* lib;
    const char* so;
    char uri[4096];
    const char* guid;
    double k, u, dt;
    int nsteps;
    fInstantiate Instantiate;
    fFreeInstance FreeInstance;
    fSetupExperiment SetupExperiment;
    fComp EnterInit, ExitInit, Terminate, Reset;
    fGetReal GetReal;
    fSetReal SetReal;
    fDoStep DoStep;
    fGetVersion GetVersion;
    fmi2Component c;
    double t;
    int failed;
} Fmu;

static void host_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    va_list ap;
    va_start(ap, message);
    print_log_line(env ? ((Fmu*)env)->index : -1, instanceName, status, category, message, ap);
    va_end(ap);
}

static double parse_double(const char* s)
{
    if (strcmp(s, "nan") == 0 || strcmp(s, "NaN") == 0) return NAN;
    return strtod(s, NULL);
}

#define SYM(f, field, name)                                                    \
    do {                                                                       \
        *(void**)(&(f)->field) = dlsym((f)->lib, name);                        \
        if ((f)->field == NULL) {                                              \
            printf("fmu%d error=missing symbol %s\n", (f)->index, name);       \
            return -1;                                                         \
        }                                                                      \
    } while (0)

static int load(Fmu* f)
{
    f->lib = dlopen(f->so, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        printf("fmu%d error=dlopen failed: %s\n", f->index, dlerror());
        return -1;
    }
    SYM(f, Instantiate, "fmi2Instantiate");
    SYM(f, FreeInstance, "fmi2FreeInstance");
    SYM(f, SetupExperiment, "fmi2SetupExperiment");
    SYM(f, EnterInit, "fmi2EnterInitializationMode");
    SYM(f, ExitInit, "fmi2ExitInitializationMode");
    SYM(f, Terminate, "fmi2Terminate");
    SYM(f, Reset, "fmi2Reset");
    SYM(f, GetReal, "fmi2GetReal");
    SYM(f, SetReal, "fmi2SetReal");
    SYM(f, DoStep, "fmi2DoStep");
    SYM(f, GetVersion, "fmi2GetVersion");
    printf("fmu%d loaded version=%s\n", f->index, f->GetVersion());
    return 0;
}

/* The value references default to the probe FMU's; -DHOST_VR_U= -DHOST_VR_Y= -DHOST_VR_K= point the
   host at another FMU (tests/test_native_shim.py drives HydraulicArm with them). */
#ifndef HOST_VR_U
#define HOST_VR_U 0
#endif
#ifndef HOST_VR_Y
#define HOST_VR_Y 1
#endif
#ifndef HOST_VR_K
#define HOST_VR_K 2
#endif
static const fmi2ValueReference VR_U = HOST_VR_U, VR_Y = HOST_VR_Y, VR_K = HOST_VR_K;

static int init(Fmu* f, double k, double u)
{
    fmi2Status st;
    st = f->SetupExperiment(f->c, 0, 0.0, 0.0, 0, 0.0);
    printf("fmu%d setupExperiment=%d\n", f->index, st);
    st = f->EnterInit(f->c);
    printf("fmu%d enterInitializationMode=%d\n", f->index, st);
    st = f->SetReal(f->c, &VR_K, 1, &k);
    printf("fmu%d setReal_k=%d\n", f->index, st);
    st = f->SetReal(f->c, &VR_U, 1, &u);
    printf("fmu%d setReal_u=%d\n", f->index, st);
    st = f->ExitInit(f->c);
    printf("fmu%d exitInitializationMode=%d\n", f->index, st);
    f->t = 0.0;
    return st >= fmi2Error ? -1 : 0;
}

int main(int argc, char** argv)
{
    int n, i, step, maxsteps = 0;
    Fmu* fmus;
    fmi2CallbackFunctions* cbs;

    if (argc < 8 || (argc - 1) % 7 != 0) {
        fprintf(stderr, "usage: %s <so> <resources_dir> <guid> <k> <u> <nsteps> <dt> [...]\n", argv[0]);
        return 2;
    }
    setvbuf(stdout, NULL, _IOLBF, 0);
    n = (argc - 1) / 7;
    fmus = calloc((size_t)n, sizeof *fmus);
    cbs = calloc((size_t)n, sizeof *cbs);
    for (i = 0; i < n; ++i) {
        Fmu* f = &fmus[i];
        char** a = argv + 1 + 7 * i;
        f->index = i;
        f->so = a[0];
        snprintf(f->uri, sizeof f->uri, "file://%s", a[1]);
        f->guid = a[2];
        f->k = parse_double(a[3]);
        f->u = parse_double(a[4]);
        f->nsteps = atoi(a[5]);
        f->dt = parse_double(a[6]);
        if (f->nsteps > maxsteps) maxsteps = f->nsteps;
        if (load(f) != 0) return 3;
    }
    for (i = 0; i < n; ++i) {
        Fmu* f = &fmus[i];
        char name[64];
        snprintf(name, sizeof name, "probe%d", i);
        cbs[i].logger = host_logger;
        cbs[i].allocateMemory = calloc;
        cbs[i].freeMemory = free;
        cbs[i].componentEnvironment = f;
        f->c = f->Instantiate(name, fmi2CoSimulation, f->guid, f->uri, &cbs[i], 0, 0);
        if (f->c == NULL) {
            printf("fmu%d instantiate=NULL\n", i);
            return 4;
        }
        printf("fmu%d instantiate=ok\n", i);
        init(f, f->k, f->u);
    }
    /* HOST_FINALIZE_PYTHON_AFTER_INIT=1: the host ends the interpreter the FMUs run in (as a
       host that embeds Python itself might); every later call must then say fmi2Fatal. */
    if (getenv("HOST_FINALIZE_PYTHON_AFTER_INIT") != NULL) {
        int (*gil_ensure)(void);
        int (*finalize)(void);
        *(void**)(&gil_ensure) = dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
        *(void**)(&finalize) = dlsym(RTLD_DEFAULT, "Py_FinalizeEx");
        if (gil_ensure == NULL || finalize == NULL) {
            printf("host finalizePython=no Python in the process\n");
        } else {
            gil_ensure();
            printf("host finalizePython=%s\n", finalize() == 0 ? "ok" : "failed");
        }
    }
    for (step = 0; step < maxsteps; ++step) {
        for (i = 0; i < n; ++i) {
            Fmu* f = &fmus[i];
            fmi2Status st;
            if (step >= f->nsteps || f->failed) continue;
            st = f->DoStep(f->c, f->t, f->dt, 1);
            printf("fmu%d doStep[%d]=%d\n", i, step, st);
            if (st == fmi2OK) {
                f->t += f->dt;
            } else if (st >= fmi2Error) {
                f->failed = 1;
            }
        }
    }
    for (i = 0; i < n; ++i) {
        Fmu* f = &fmus[i];
        double y = NAN;
        fmi2Status st = f->GetReal(f->c, &VR_Y, 1, &y);
        printf("fmu%d getReal_y=%d\n", i, st);
        printf("fmu%d y=%.17g\n", i, y);
        printf("fmu%d t=%.17g\n", i, f->t);
        if (f->failed) {
            double zero = 0.0;
            st = f->Reset(f->c);
            printf("fmu%d reset=%d\n", i, st);
            init(f, 1.0, zero);
            st = f->DoStep(f->c, 0.0, f->dt, 1);
            printf("fmu%d afterReset_doStep=%d\n", i, st);
            st = f->GetReal(f->c, &VR_Y, 1, &y);
            printf("fmu%d afterReset_y=%.17g\n", i, y);
        }
        st = f->Terminate(f->c);
        printf("fmu%d terminate=%d\n", i, st);
        f->FreeInstance(f->c);
        printf("fmu%d freed\n", i);
    }
    for (i = 0; i < n; ++i) dlclose(fmus[i].lib);
    printf("done\n");
    free(fmus);
    free(cbs);
    return 0;
}
