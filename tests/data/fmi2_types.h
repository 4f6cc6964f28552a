/*
 * fmi2_types.h -- what our FMI 2.0 C hosts share (fmi2_host.c, fmi2_closed_loop_host.c): the FMI 2.0
 * types, as the standard's fmi2TypesPlatform.h and fmi2FunctionTypes.h define them, and the line
 * a host prints for an FMU's log message.
 */
#ifndef FMI2_TYPES_H
#define FMI2_TYPES_H

#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>

typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char* fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* "LOG fmu<i> instance=... status=... category=... msg=..." for the tests to read (fmu: the host's
   index of the FMU, -1 if unknown). */
static void print_log_line(int fmu, fmi2String instance, fmi2Status status, fmi2String category, fmi2String message,
                           va_list ap)
{
    char text[8192];
    vsnprintf(text, sizeof text, message, ap);
    printf("LOG fmu%d instance=%s status=%d category=%s msg=%s\n", fmu, instance ? instance : "(null)", (int)status,
           category ? category : "(null)", text);
    fflush(stdout);
}

#endif
