/*
 * FMI 2.0 co-simulation master in plain C for tests/test_closed_loop_on_aarch64.py: it runs a
 * closed loop of several FMUs (plant, controller, trajectory) exactly as the orchestrator's
 * fixed-step loop does (orchestrator/core/algorithm.py), so that its rows can be compared bit
 * for bit with the orchestrator's on another machine or under qemu.
 *
 * usage: fmi2_closed_loop_host PLAN      (PLAN: a text file, one command a line, run in order)
 *   load <binary.so>                               dlopen (RTLD_NOW|RTLD_LOCAL) the next FMU
 *   instantiate <fmu> <instance> <guid> <resources_dir>
 *   setup <fmu> <stop time, hex bits>              fmi2SetupExperiment(no tolerance, 0, stop)
 *   real <fmu> <vr> <hex bits> | integer <fmu> <vr> <int> | boolean <fmu> <vr> <0|1>
 *   string <fmu> <vr> <text to the end of the line>
 *   init <fmu>                                     fmi2EnterInitializationMode, fmi2ExitInitializationMode
 *   outputs <fmu> <vr> ...                         these Reals are the next columns of the row
 *   driven <values, hex bits, one per communication point>   the next column, set by the master
 *   inputs <fmu> <vr> <column> ...                 set from these columns of the row (column 0: time)
 *   calls get|put <fmu> ...                        what happens at each communication point
 *   run <steps> <step, hex bits>                   the loop; every row printed; then fmi2DoStep of
 *                                                  every FMU in load order from t_k = k * step
 * A row is printed as "row <k>" and each column's float64 bits (16 hex digits). FMU log lines
 * start with "LOG"; a call worse than fmi2Warning prints "error <call> <fmu> <status>" and ends
 * the run (exit 1). Exit 2: a bad plan or a missing symbol.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_types.h"

#define MAX_FMUS 8
#define MAX_PORT 256
#define MAX_COLUMNS 1024

typedef struct {
    void* lib;
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*, fmi2Boolean,
                                 fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInit)(fmi2Component);
    fmi2Status (*ExitInit)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2CallbackFunctions callbacks;
    fmi2Component c;
    int index;
    /* outputs: read into row[out_column .. out_column + n_out) */
    fmi2ValueReference out_vr[MAX_PORT];
    size_t n_out, out_column;
    /* inputs: set from row[in_column[j]] */
    fmi2ValueReference in_vr[MAX_PORT];
    size_t in_column[MAX_PORT], n_in;
    double in_buffer[MAX_PORT];
} Fmu;

typedef struct {
    size_t column;
    double* values;
    size_t n;
} Driven;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static double row[MAX_COLUMNS];
static size_t n_columns = 1; /* column 0: time */
static Driven driven[MAX_PORT];
static size_t n_driven;
static struct { int put; int fmu; } calls[4 * MAX_FMUS];
static size_t n_calls;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list ap;
    va_start(ap, message);
    print_log_line(env ? ((Fmu*)env)->index : -1, instance, status, category, message, ap);
    va_end(ap);
}

static double from_bits(const char* text)
{
    uint64_t bits = strtoull(text, NULL, 16);
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

static void print_bits(double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    printf(" %016llx", (unsigned long long)bits);
}

static void fail(const char* what)
{
    printf("plan error: %s\n", what);
    exit(2);
}

static int check(fmi2Status status, const char* call, int fmu)
{
    if (status > fmi2Warning) {
        printf("error %s fmu%d %d\n", call, fmu, (int)status);
        return 1;
    }
    return 0;
}

#define SYM(f, field, name)                                            \
    do {                                                               \
        *(void**)(&(f)->field) = dlsym((f)->lib, name);                \
        if ((f)->field == NULL) fail("missing symbol " name);          \
    } while (0)

static Fmu* fmu_at(const char* token)
{
    int i = token ? atoi(token) : -1;
    if (i < 0 || i >= n_fmus) fail("no such fmu");
    return &fmus[i];
}

static int run(long steps, double step)
{
    long k;
    size_t i, j;
    for (k = 0; k <= steps; ++k) {
        double t = 0.0 + (double)k * step; /* the orchestrator's start_time + k * step */
        row[0] = t;
        for (i = 0; i < n_driven; ++i) {
            if ((size_t)k >= driven[i].n) fail("a driven column has fewer values than points");
            row[driven[i].column] = driven[i].values[k];
        }
        for (i = 0; i < n_calls; ++i) {
            Fmu* f = &fmus[calls[i].fmu];
            if (calls[i].put) {
                for (j = 0; j < f->n_in; ++j) f->in_buffer[j] = row[f->in_column[j]];
                if (check(f->SetReal(f->c, f->in_vr, f->n_in, f->in_buffer), "fmi2SetReal", f->index)) return 1;
            } else if (check(f->GetReal(f->c, f->out_vr, f->n_out, row + f->out_column), "fmi2GetReal", f->index)) {
                return 1;
            }
        }
        printf("row %ld", k);
        for (i = 0; i < n_columns; ++i) print_bits(row[i]);
        printf("\n");
        if (k == steps) break;
        for (i = 0; i < (size_t)n_fmus; ++i) {
            if (check(fmus[i].DoStep(fmus[i].c, t, step, 1), "fmi2DoStep", (int)i)) return 1;
        }
    }
    return 0;
}

int main(int argc, char** argv)
{
    FILE* plan;
    char* line = NULL;
    size_t capacity = 0;
    int status = 0, i;
    if (argc != 2) {
        fprintf(stderr, "usage: %s PLAN\n", argv[0]);
        return 2;
    }
    setvbuf(stdout, NULL, _IOLBF, 0);
    plan = fopen(argv[1], "r");
    if (plan == NULL) fail("cannot open the plan");
    while (status == 0 && getline(&line, &capacity, plan) > 0) {
        char* rest = NULL;
        char* command;
        line[strcspn(line, "\n")] = '\0';
        command = strtok_r(line, " ", &rest);
        if (command == NULL) continue;
        if (strcmp(command, "load") == 0) {
            Fmu* f;
            if (n_fmus == MAX_FMUS) fail("too many fmus");
            f = &fmus[n_fmus];
            f->index = n_fmus++;
            f->lib = dlopen(strtok_r(NULL, " ", &rest), RTLD_NOW | RTLD_LOCAL);
            if (f->lib == NULL) {
                printf("plan error: dlopen: %s\n", dlerror());
                return 2;
            }
            SYM(f, Instantiate, "fmi2Instantiate");
            SYM(f, FreeInstance, "fmi2FreeInstance");
            SYM(f, SetupExperiment, "fmi2SetupExperiment");
            SYM(f, EnterInit, "fmi2EnterInitializationMode");
            SYM(f, ExitInit, "fmi2ExitInitializationMode");
            SYM(f, Terminate, "fmi2Terminate");
            SYM(f, GetReal, "fmi2GetReal");
            SYM(f, SetReal, "fmi2SetReal");
            SYM(f, SetInteger, "fmi2SetInteger");
            SYM(f, SetBoolean, "fmi2SetBoolean");
            SYM(f, SetString, "fmi2SetString");
            SYM(f, DoStep, "fmi2DoStep");
        } else if (strcmp(command, "instantiate") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            const char* name = strtok_r(NULL, " ", &rest);
            const char* guid = strtok_r(NULL, " ", &rest);
            char uri[4096];
            snprintf(uri, sizeof uri, "file://%s", rest);
            f->callbacks.logger = logger;
            f->callbacks.allocateMemory = calloc;
            f->callbacks.freeMemory = free;
            f->callbacks.componentEnvironment = f;
            f->c = f->Instantiate(name, fmi2CoSimulation, guid, uri, &f->callbacks, 0, 1);
            if (f->c == NULL) {
                printf("error fmi2Instantiate fmu%d NULL\n", f->index);
                status = 1;
            }
        } else if (strcmp(command, "setup") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            status = check(f->SetupExperiment(f->c, 0, 0.0, 0.0, 1, from_bits(strtok_r(NULL, " ", &rest))),
                           "fmi2SetupExperiment", f->index);
        } else if (strcmp(command, "real") == 0 || strcmp(command, "integer") == 0 || strcmp(command, "boolean") == 0 ||
                   strcmp(command, "string") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(strtok_r(NULL, " ", &rest), NULL, 10);
            if (command[0] == 'r') {
                double value = from_bits(strtok_r(NULL, " ", &rest));
                status = check(f->SetReal(f->c, &vr, 1, &value), "fmi2SetReal", f->index);
            } else if (command[0] == 'i') {
                fmi2Integer value = atoi(strtok_r(NULL, " ", &rest));
                status = check(f->SetInteger(f->c, &vr, 1, &value), "fmi2SetInteger", f->index);
            } else if (command[0] == 'b') {
                fmi2Boolean value = atoi(strtok_r(NULL, " ", &rest));
                status = check(f->SetBoolean(f->c, &vr, 1, &value), "fmi2SetBoolean", f->index);
            } else {
                fmi2String value = rest;
                status = check(f->SetString(f->c, &vr, 1, &value), "fmi2SetString", f->index);
            }
        } else if (strcmp(command, "init") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            status = check(f->EnterInit(f->c), "fmi2EnterInitializationMode", f->index) ||
                     check(f->ExitInit(f->c), "fmi2ExitInitializationMode", f->index);
        } else if (strcmp(command, "outputs") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            char* token;
            f->out_column = n_columns;
            while ((token = strtok_r(NULL, " ", &rest)) != NULL) {
                if (f->n_out == MAX_PORT || n_columns == MAX_COLUMNS) fail("too many outputs");
                f->out_vr[f->n_out++] = (fmi2ValueReference)strtoul(token, NULL, 10);
                ++n_columns;
            }
        } else if (strcmp(command, "driven") == 0) {
            Driven* d = &driven[n_driven++];
            char* token;
            size_t room = 16;
            d->column = n_columns++;
            d->values = malloc(room * sizeof *d->values);
            while ((token = strtok_r(NULL, " ", &rest)) != NULL) {
                if (d->n == room) d->values = realloc(d->values, (room *= 2) * sizeof *d->values);
                d->values[d->n++] = from_bits(token);
            }
        } else if (strcmp(command, "inputs") == 0) {
            Fmu* f = fmu_at(strtok_r(NULL, " ", &rest));
            char* token;
            while ((token = strtok_r(NULL, " ", &rest)) != NULL) {
                if (f->n_in == MAX_PORT) fail("too many inputs");
                f->in_vr[f->n_in] = (fmi2ValueReference)strtoul(token, NULL, 10);
                token = strtok_r(NULL, " ", &rest);
                if (token == NULL) fail("an input without its column");
                f->in_column[f->n_in++] = strtoul(token, NULL, 10);
            }
        } else if (strcmp(command, "calls") == 0) {
            char* token;
            while ((token = strtok_r(NULL, " ", &rest)) != NULL) {
                if (n_calls == sizeof calls / sizeof calls[0]) fail("too many calls");
                calls[n_calls].put = strcmp(token, "put") == 0;
                calls[n_calls++].fmu = fmu_at(strtok_r(NULL, " ", &rest))->index;
            }
        } else if (strcmp(command, "run") == 0) {
            long steps = strtol(strtok_r(NULL, " ", &rest), NULL, 10);
            status = run(steps, from_bits(strtok_r(NULL, " ", &rest)));
        } else {
            fail(command);
        }
    }
    free(line);
    fclose(plan);
    for (i = 0; i < n_fmus; ++i) {
        if (fmus[i].c != NULL) {
            fmus[i].Terminate(fmus[i].c);
            fmus[i].FreeInstance(fmus[i].c);
        }
    }
    printf("done\n");
    return status;
}
