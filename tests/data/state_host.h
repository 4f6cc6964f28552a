/*
 * state_host.h -- what the FMU-state C hosts share (state_handle_host.c, state_misuse_host.c):
 * loading one of our FMUs' libraries, FMI 2.0 or 3.0, its state functions, and an instance
 * started up to step mode. Messages are printed "LOG status=<s> msg=<text>" unless host_quiet.
 */
#ifndef STATE_HOST_H
#define STATE_HOST_H

#include <dlfcn.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *Instance;
typedef void *State;

/* FMI 2.0 */
typedef void (*Logger2)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger2 logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} Callbacks2;
typedef Instance (*Instantiate2)(const char *, int, const char *, const char *, const Callbacks2 *, int, int);
typedef int (*Setup2)(Instance, int, double, double, int, double);

/* FMI 3.0 */
typedef void (*Logger3)(void *, int, const char *, const char *);
typedef Instance (*Instantiate3)(const char *, const char *, const char *, bool, bool, bool, bool, const unsigned *,
                                 size_t, void *, Logger3, void *);
typedef int (*Enter3)(Instance, bool, double, double, bool, double);

/* both */
typedef int (*NoArgs)(Instance);
typedef void (*FreeInstance)(Instance);
typedef int (*GetState)(Instance, State *);
typedef int (*SetState)(Instance, State);
typedef int (*FreeState)(Instance, State *);
typedef int (*StateSize)(Instance, State, size_t *);
typedef int (*Serialize)(Instance, State, char *, size_t);
typedef int (*Deserialize)(Instance, const char *, size_t, State *);

/* The library's state functions, by FMI version. */
typedef struct {
    int version; /* 2 or 3 */
    void *library;
    GetState get_state;
    SetState set_state;
    FreeState free_state;
    StateSize state_size;
    Serialize serialize;
    Deserialize deserialize;
    FreeInstance free_instance;
} StateApi;

static int host_quiet; /* no LOG lines (a host's loop of many calls) */

static void log_fmi2(void *env, const char *name, int status, const char *category, const char *fmt, ...)
{
    char text[4096];
    va_list ap;
    (void)env, (void)name, (void)category;
    if (host_quiet) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    printf("LOG status=%d msg=%s\n", status, text);
}

static void log_fmi3(void *env, int status, const char *category, const char *message)
{
    (void)env, (void)category;
    if (!host_quiet) printf("LOG status=%d msg=%s\n", status, message);
}

static void *need(void *library, const char *name)
{
    void *f = dlsym(library, name);
    if (f == NULL) {
        printf("missing %s\n", name);
        exit(3);
    }
    return f;
}

/* argv[1] "2" or "3", argv[2] the library: its state functions; exits 2/3 on a bad call. */
static StateApi load_state_api(int argc, char **argv, int expected_argc, const char *usage)
{
    StateApi api;
    if (argc != expected_argc || (argv[1][0] != '2' && argv[1][0] != '3') || argv[1][1] != '\0') {
        fprintf(stderr, "usage: %s %s\n", argv[0], usage);
        exit(2);
    }
    api.version = argv[1][0] - '0';
    api.library = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (api.library == NULL) {
        printf("dlopen failed: %s\n", dlerror());
        exit(3);
    }
#define FN(name2, name3) need(api.library, api.version == 2 ? name2 : name3)
    api.get_state = (GetState)FN("fmi2GetFMUstate", "fmi3GetFMUState");
    api.set_state = (SetState)FN("fmi2SetFMUstate", "fmi3SetFMUState");
    api.free_state = (FreeState)FN("fmi2FreeFMUstate", "fmi3FreeFMUState");
    api.state_size = (StateSize)FN("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize");
    api.serialize = (Serialize)FN("fmi2SerializeFMUstate", "fmi3SerializeFMUState");
    api.deserialize = (Deserialize)FN("fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState");
    api.free_instance = (FreeInstance)FN("fmi2FreeInstance", "fmi3FreeInstance");
#undef FN
    return api;
}

/* A new instance named name of the FMU whose resources are resources_dir, initialized (start
 * time 0); exits 3 saying "start failed" if any call fails. */
static Instance start_instance(const StateApi *api, const char *name, const char *resources_dir)
{
    static Callbacks2 callbacks2 = {log_fmi2, calloc, free, NULL, NULL};
    char resources[4096];
    Instance c;
    int ok;
    if (api->version == 2) {
        snprintf(resources, sizeof resources, "file://%s", resources_dir);
        c = ((Instantiate2)need(api->library, "fmi2Instantiate"))(name, 1, "", resources, &callbacks2, 0, 0);
        ok = c != NULL && ((Setup2)need(api->library, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0) == 0 &&
             ((NoArgs)need(api->library, "fmi2EnterInitializationMode"))(c) == 0 &&
             ((NoArgs)need(api->library, "fmi2ExitInitializationMode"))(c) == 0;
    } else {
        snprintf(resources, sizeof resources, "%s/", resources_dir);
        c = ((Instantiate3)need(api->library, "fmi3InstantiateCoSimulation"))(
            name, "", resources, false, false, false, false, NULL, 0, NULL, log_fmi3, NULL);
        ok = c != NULL && ((Enter3)need(api->library, "fmi3EnterInitializationMode"))(c, false, 0.0, 0.0, false, 0.0) == 0 &&
             ((NoArgs)need(api->library, "fmi3ExitInitializationMode"))(c) == 0;
    }
    if (!ok) {
        printf("start failed\n");
        exit(3);
    }
    return c;
}

#endif
