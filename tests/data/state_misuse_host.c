/*
 * state_misuse_host.c -- a C host that misuses FMU states the way a buggy host does, on one of our
 * FMUs' libraries, FMI 2.0 or 3.0, to be run under valgrind (tests/test_native_shim.py, issue 24
 * item 4): frees a state and passes it again (a second free through a copy, the freed state where
 * the address of a state variable belongs, to get, deserialize, set, size and serialize), passes
 * garbage (a handle the FMU never gave, a misaligned address), then in `churn` mode gets and
 * frees states many times and reports the heap in use, and the most live states at once.
 *
 * usage: state_misuse_host 2|3 <library.so> <resources dir> misuse|churn
 *
 * Prints "<case>=<status>" for each call, "LOG status=<s> msg=<text>" for each message and "done"
 * at the end; a crash is a signal exit.
 */
#include <dlfcn.h>
#include <malloc.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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

typedef int (*NoArgs)(Instance);
typedef void (*FreeInstance)(Instance);
typedef int (*GetState)(Instance, State *);
typedef int (*SetState)(Instance, State);
typedef int (*FreeState)(Instance, State *);
typedef int (*StateSize)(Instance, State, size_t *);
typedef int (*Serialize)(Instance, State, char *, size_t);
typedef int (*Deserialize)(Instance, const char *, size_t, State *);

static int quiet; /* churn: no log lines for the many calls */

static void log_fmi2(void *env, const char *name, int status, const char *category, const char *fmt, ...)
{
    char text[4096];
    va_list ap;
    (void)env, (void)name, (void)category;
    if (quiet) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    printf("LOG status=%d msg=%s\n", status, text);
}

static void log_fmi3(void *env, int status, const char *category, const char *message)
{
    (void)env, (void)category;
    if (!quiet) printf("LOG status=%d msg=%s\n", status, message);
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

int main(int argc, char **argv)
{
    int v, churn;
    void *library;
    char resources[4096];
    Instance a;
    GetState get_state;
    SetState set_state;
    FreeState free_state;
    StateSize state_size;
    Serialize serialize;
    Deserialize deserialize;
    State state = NULL, copy, garbage, first = NULL;
    size_t size = 0;
    static char buffer[65536];
    static Callbacks2 callbacks2 = {log_fmi2, calloc, free, NULL, NULL};

    if (argc != 5 || (argv[1][0] != '2' && argv[1][0] != '3')) {
        fprintf(stderr, "usage: %s 2|3 <library.so> <resources dir> misuse|churn\n", argv[0]);
        return 2;
    }
    v = argv[1][0] - '0';
    churn = strcmp(argv[4], "churn") == 0;
    library = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        printf("dlopen failed: %s\n", dlerror());
        return 3;
    }
#define FN(name2, name3) need(library, v == 2 ? name2 : name3)
    get_state = (GetState)FN("fmi2GetFMUstate", "fmi3GetFMUState");
    set_state = (SetState)FN("fmi2SetFMUstate", "fmi3SetFMUState");
    free_state = (FreeState)FN("fmi2FreeFMUstate", "fmi3FreeFMUState");
    state_size = (StateSize)FN("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize");
    serialize = (Serialize)FN("fmi2SerializeFMUstate", "fmi3SerializeFMUState");
    deserialize = (Deserialize)FN("fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState");
    if (v == 2) {
        snprintf(resources, sizeof resources, "file://%s", argv[3]);
        a = ((Instantiate2)need(library, "fmi2Instantiate"))("misuse", 1, "", resources, &callbacks2, 0, 0);
        if (a == NULL || ((Setup2)need(library, "fmi2SetupExperiment"))(a, 0, 0.0, 0.0, 0, 0.0) != 0 ||
            ((NoArgs)need(library, "fmi2EnterInitializationMode"))(a) != 0) {
            printf("start failed\n");
            return 3;
        }
    } else {
        snprintf(resources, sizeof resources, "%s/", argv[3]);
        a = ((Instantiate3)need(library, "fmi3InstantiateCoSimulation"))("misuse", "", resources, false, false, false,
                                                                        false, NULL, 0, NULL, log_fmi3, NULL);
        if (a == NULL || ((Enter3)need(library, "fmi3EnterInitializationMode"))(a, false, 0.0, 0.0, false, 0.0) != 0) {
            printf("start failed\n");
            return 3;
        }
    }
    if (((NoArgs)FN("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"))(a) != 0) {
        printf("start failed\n");
        return 3;
    }

    if (churn) {
        /* the heap in use after 2000 and after 50000 get/free cycles (the first freed handle must
         * still be told apart), then live states up to the layer's limit */
        int i, refused = 0, live = 0;
        static State held[9000];
        quiet = 1;
        for (i = 0; i < 50000; ++i) {
            if (get_state(a, &state) != 0) refused++;
            if (i == 0) first = state;
            if (free_state(a, &state) != 0) refused++;
            if (i == 1999) printf("heap_after_2000=%zu\n", mallinfo2().uordblks);
        }
        printf("heap_after_50000=%zu\n", mallinfo2().uordblks);
        printf("churn_refused=%d\n", refused);
        quiet = 0;
        printf("first_freed_set=%d\n", set_state(a, first));
        quiet = 1;
        for (i = 0; i < 9000; ++i) {
            held[i] = NULL;
            if (i == 8192) quiet = 0; /* the layer's limit: this get says why it is refused */
            if (get_state(a, &held[i]) != 0) break;
            live++;
        }
        quiet = 0;
        printf("most_live=%d\n", live);
        for (i = 0; i < live; ++i) free_state(a, &held[i]);
        printf("after_limit_get=%d\n", get_state(a, &state));
        printf("after_limit_free=%d\n", free_state(a, &state));
    } else {
        printf("get=%d\n", get_state(a, &state));
        printf("size=%d\n", state_size(a, state, &size));
        printf("serialize=%d\n", serialize(a, state, buffer, sizeof buffer));
        copy = state;
        printf("free=%d\n", free_state(a, &state));
        printf("free_cleared=%d\n", state == NULL);
        printf("free_null=%d\n", free_state(a, &state));    /* *FMUstate NULL: ignored (FMI 3.0 2.2.7.4) */
        printf("free_no_pointer=%d\n", free_state(a, NULL)); /* no pointer at all: ignored too */
        fflush(stdout);
        /* the freed state again: through the host's copy, and where its variable's address belongs */
        printf("double_free=%d\n", free_state(a, &copy));
        printf("freed_as_address_free=%d\n", free_state(a, (State *)copy));
        printf("freed_as_address_get=%d\n", get_state(a, (State *)copy));
        printf("freed_as_address_deserialize=%d\n", deserialize(a, buffer, size, (State *)copy));
        printf("freed_set=%d\n", set_state(a, copy));
        printf("freed_size=%d\n", state_size(a, copy, &size));
        printf("freed_serialize=%d\n", serialize(a, copy, buffer, sizeof buffer));
        printf("freed_get_into=%d\n", get_state(a, &copy));
        fflush(stdout);
        /* a new state: the freed one's slot is reused, its old handle still refused */
        printf("get_again=%d\n", get_state(a, &state));
        printf("old_handle_set=%d\n", set_state(a, copy));
        printf("new_handle_set=%d\n", set_state(a, state));
        /* garbage: a value the FMU never gave, in the host's variable and as a handle */
        garbage = (State)(uintptr_t)0x7f00deadbee0u;
        printf("garbage_set=%d\n", set_state(a, garbage));
        printf("garbage_size=%d\n", state_size(a, garbage, &size));
        printf("garbage_free=%d\n", free_state(a, &garbage));
        printf("garbage_get_into=%d\n", get_state(a, &garbage));
        /* a misaligned address for the state variable: never read */
        printf("misaligned_free=%d\n", free_state(a, (State *)(uintptr_t)0x7f00deadbee3u));
        printf("misaligned_get=%d\n", get_state(a, (State *)(uintptr_t)0x7f00deadbee3u));
        printf("still_good_set=%d\n", set_state(a, state));
        printf("last_free=%d\n", free_state(a, &state));
        fflush(stdout);
    }
    ((FreeInstance)FN("fmi2FreeInstance", "fmi3FreeInstance"))(a);
    printf("done\n");
    return 0;
}
