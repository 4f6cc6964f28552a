/*
 * Drives fmu_build/native/python_runtime.c alone (tests/test_foreign_machine.py): ensure a runtime,
 * then run Python code given as argv[1] under the GIL, as our FMU layers do.  Prints
 * "ensure=<rc> version=0x<MMmm> owned=<0|1>", the message and the C environment's PYTHONHOME
 * afterwards; exit 0 if the code ran, 1 if the runtime could not be had, 2 if the code raised.
 */
#include <stdio.h>
#include <stdlib.h>

#include "python_runtime.h"

typedef int (*fp_GILState_Ensure)(void);
typedef void (*fp_GILState_Release)(int);
typedef int (*fp_RunSimpleString)(const char*);

int main(int argc, char** argv)
{
    char message[8192];
    int rc, gil, ran;
    fp_GILState_Ensure ensure_gil;
    fp_GILState_Release release_gil;
    fp_RunSimpleString run;

    if (argc != 2) {
        fprintf(stderr, "usage: %s <python code>\n", argv[0]);
        return 64;
    }
    rc = hydroarm_python_ensure(message, sizeof message);
    printf("ensure=%d version=0x%04x owned=%d\nmessage=%s\n", rc, hydroarm_python_version(), hydroarm_python_owned(),
           message);
    printf("PYTHONHOME after=%s\n", getenv("PYTHONHOME") != NULL ? getenv("PYTHONHOME") : "(unset)");
    if (rc != 0) return 1;
    *(void**)(&ensure_gil) = hydroarm_python_symbol("PyGILState_Ensure");
    *(void**)(&release_gil) = hydroarm_python_symbol("PyGILState_Release");
    *(void**)(&run) = hydroarm_python_symbol("PyRun_SimpleString");
    if (ensure_gil == NULL || release_gil == NULL || run == NULL) {
        printf("missing C-API symbol\n");
        return 1;
    }
    fflush(stdout);
    gil = ensure_gil(); /* the contract: ensure returned without the GIL held */
    ran = run(argv[1]);
    release_gil(gil);
    fflush(stdout);
    return ran == 0 ? 0 : 2;
}
