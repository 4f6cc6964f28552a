/*
 * A Windows FMI 3.0 host for tests/test_cross_platform.py, run under wine: does an FMI 3.0 FMU's
 * x86_64-windows binary load, export the FMI 3.0 functions named on the command line (the test
 * takes them from the standard's fmi3Functions.h), and answer fmi3InstantiateCoSimulation?
 * Compiled against the standard's headers as fmpy ships them (fmpy/c-code: -I to it).
 *
 * usage: fmi3_win_check <binary.dll> <resource path> <instantiationToken> <function> [...]
 * Prints "key=value" lines:
 *   load=ok | load=failed error=<GetLastError> <system text>   (exit 3 when it does not load)
 *   missing=<name>  for every function named that the DLL does not export; exports=<found>/<named>
 *   version=<fmi3GetVersion()>
 *   LOG status=<s> category=<c> msg=<text>  for every message the FMU logs
 *   instantiate=ok | instantiate=NULL                           (exit 4 when NULL)
 *   doStep=<status> ... freed  when it instantiated (a step of 0.005 s after initialisation)
 *   done
 * Exit 0 means the host ran to the end; statuses are printed, not judged.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <windows.h>

#include "fmi3FunctionTypes.h"
#include "win_load_check.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    printf("LOG status=%d category=%s msg=%s\n", (int)status, category ? category : "", message ? message : "");
    fflush(stdout);
}

int main(int argc, char **argv)
{
    HMODULE lib;
    fmi3Instance c;
    fmi3GetVersionTYPE *getVersion;
    fmi3InstantiateCoSimulationTYPE *instantiate;

    if (argc < 5) {
        fprintf(stderr, "usage: %s BINARY.dll RESOURCE_PATH TOKEN FUNCTION [...]\n", argv[0]);
        return 2;
    }
    lib = load_or_report(argv[1]);
    if (lib == NULL) return 3;
    report_exports(lib, (const char *const *)(argv + 4), argc - 4);
    getVersion = (fmi3GetVersionTYPE *)(void *)GetProcAddress(lib, "fmi3GetVersion");
    instantiate = (fmi3InstantiateCoSimulationTYPE *)(void *)GetProcAddress(lib, "fmi3InstantiateCoSimulation");
    if (getVersion != NULL) printf("version=%s\n", getVersion());
    if (instantiate == NULL) return 5;
    c = instantiate("win_check", argv[3], argv[2], fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL, log_message,
                    NULL);
    if (c == NULL) {
        printf("instantiate=NULL\ndone\n");
        return 4;
    }
    printf("instantiate=ok\n");
    {
        fmi3EnterInitializationModeTYPE *enter =
            (fmi3EnterInitializationModeTYPE *)(void *)GetProcAddress(lib, "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *exit_ =
            (fmi3ExitInitializationModeTYPE *)(void *)GetProcAddress(lib, "fmi3ExitInitializationMode");
        fmi3DoStepTYPE *doStep = (fmi3DoStepTYPE *)(void *)GetProcAddress(lib, "fmi3DoStep");
        fmi3FreeInstanceTYPE *freeInstance = (fmi3FreeInstanceTYPE *)(void *)GetProcAddress(lib, "fmi3FreeInstance");
        fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
        fmi3Float64 last = 0.0;
        printf("enterInitializationMode=%d\n", enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        printf("exitInitializationMode=%d\n", exit_(c));
        printf("doStep=%d\n", doStep(c, 0.0, 0.005, fmi3True, &event, &terminate, &early, &last));
        freeInstance(c);
        printf("freed\n");
    }
    printf("done\n");
    return 0;
}
