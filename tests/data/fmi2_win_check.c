/*
 * A Windows FMI 2.0 host for tests/test_cross_platform.py, run under wine: does an FMU's win64
 * binary load, export every FMI 2.0 co-simulation function, and answer fmi2Instantiate?
 *
 * usage: fmi2_win_check <binary.dll> <resource URI> <guid>
 * Prints "key=value" lines:
 *   load=ok | load=failed error=<GetLastError> <system text>   (exit 3 when it does not load)
 *   missing=<name>  for every FMI 2.0 function the DLL does not export; exports=<found>/<all>
 *   version=<fmi2GetVersion()>  types_platform=<fmi2GetTypesPlatform()>
 *   LOG status=<s> category=<c> msg=<text>  for every message the FMU logs
 *   instantiate=ok | instantiate=NULL                           (exit 4 when NULL)
 *   doStep=<status> ... freed  when it instantiated (a step of 0.005 s after initialisation)
 *   done
 * Exit 0 means the host ran to the end; statuses are printed, not judged.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <windows.h>

#include "win_load_check.h"

typedef void *fmi2Component;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status;

typedef struct {
    void (*logger)(void *, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*fInstantiate)(fmi2String, int, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                      fmi2Boolean, fmi2Boolean);
typedef const char *(*fString)(void);
typedef void (*fFree)(fmi2Component);
typedef fmi2Status (*fSetup)(fmi2Component, fmi2Boolean, double, double, fmi2Boolean, double);
typedef fmi2Status (*fComp)(fmi2Component);
typedef fmi2Status (*fDoStep)(fmi2Component, double, double, fmi2Boolean);

/* FMI 2.0 section 2.1 and 4.2: the functions every co-simulation FMU must export. */
static const char *const FMI2_CS_FUNCTIONS[] = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
};

static void logger(void *env, fmi2String instance, fmi2Status status, fmi2String category, fmi2String message, ...)
{
    char buf[8192];
    va_list ap;
    (void)env;
    (void)instance;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    printf("LOG status=%d category=%s msg=%s\n", status, category ? category : "", buf);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    HMODULE lib;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fString getVersion, getTypesPlatform;
    fInstantiate instantiate;

    if (argc != 4) {
        fprintf(stderr, "usage: %s BINARY.dll RESOURCE_URI GUID\n", argv[0]);
        return 2;
    }
    lib = load_or_report(argv[1]);
    if (lib == NULL) return 3;
    report_exports(lib, FMI2_CS_FUNCTIONS, (int)(sizeof FMI2_CS_FUNCTIONS / sizeof FMI2_CS_FUNCTIONS[0]));
    getVersion = (fString)(void *)GetProcAddress(lib, "fmi2GetVersion");
    getTypesPlatform = (fString)(void *)GetProcAddress(lib, "fmi2GetTypesPlatform");
    instantiate = (fInstantiate)(void *)GetProcAddress(lib, "fmi2Instantiate");
    if (getVersion != NULL) printf("version=%s\n", getVersion());
    if (getTypesPlatform != NULL) printf("types_platform=%s\n", getTypesPlatform());
    if (instantiate == NULL) return 5;
    c = instantiate("win_check", 1 /* fmi2CoSimulation */, argv[3], argv[2], &callbacks, 0, 1);
    if (c == NULL) {
        printf("instantiate=NULL\ndone\n");
        return 4;
    }
    printf("instantiate=ok\n");
    {
        fSetup setup = (fSetup)(void *)GetProcAddress(lib, "fmi2SetupExperiment");
        fComp enter = (fComp)(void *)GetProcAddress(lib, "fmi2EnterInitializationMode");
        fComp exit_ = (fComp)(void *)GetProcAddress(lib, "fmi2ExitInitializationMode");
        fDoStep doStep = (fDoStep)(void *)GetProcAddress(lib, "fmi2DoStep");
        fFree freeInstance = (fFree)(void *)GetProcAddress(lib, "fmi2FreeInstance");
        printf("setupExperiment=%d\n", setup(c, 0, 0.0, 0.0, 0, 0.0));
        printf("enterInitializationMode=%d\n", enter(c));
        printf("exitInitializationMode=%d\n", exit_(c));
        printf("doStep=%d\n", doStep(c, 0.0, 0.005, 1));
        freeInstance(c);
        printf("freed\n");
    }
    printf("done\n");
    return 0;
}
