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
#include <malloc.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "state_host.h"

/* The heap in use (bytes). mallinfo, not mallinfo2 (glibc 2.33): the host is also built with the
 * ziglang package against the glibc 2.17 baseline, where only mallinfo exists; its int fields
 * hold the few MB this host allocates. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
static size_t heap_in_use(void) { return (size_t)(unsigned)mallinfo().uordblks; }
#pragma GCC diagnostic pop

int main(int argc, char **argv)
{
    StateApi api = load_state_api(argc, argv, 5, "2|3 <library.so> <resources dir> misuse|churn");
    int churn = strcmp(argv[4], "churn") == 0;
    Instance a = start_instance(&api, "misuse", argv[3]);
    State state = NULL, copy, garbage, first = NULL;
    size_t size = 0;
    static char buffer[65536];

    if (churn) {
        /* the heap in use after 2000 and after 50000 get/free cycles (the first freed handle must
         * still be told apart), then live states up to the layer's limit */
        int i, refused = 0, live = 0;
        static State held[9000];
        host_quiet = 1;
        for (i = 0; i < 50000; ++i) {
            if (api.get_state(a, &state) != 0) refused++;
            if (i == 0) first = state;
            if (api.free_state(a, &state) != 0) refused++;
            if (i == 1999) printf("heap_after_2000=%zu\n", heap_in_use());
        }
        printf("heap_after_50000=%zu\n", heap_in_use());
        printf("churn_refused=%d\n", refused);
        host_quiet = 0;
        printf("first_freed_set=%d\n", api.set_state(a, first));
        host_quiet = 1;
        for (i = 0; i < 9000; ++i) {
            held[i] = NULL;
            if (i == 8192) host_quiet = 0; /* the layer's limit: this get says why it is refused */
            if (api.get_state(a, &held[i]) != 0) break;
            live++;
        }
        host_quiet = 0;
        printf("most_live=%d\n", live);
        for (i = 0; i < live; ++i) api.free_state(a, &held[i]);
        printf("after_limit_get=%d\n", api.get_state(a, &state));
        printf("after_limit_free=%d\n", api.free_state(a, &state));
    } else {
        printf("get=%d\n", api.get_state(a, &state));
        printf("size=%d\n", api.state_size(a, state, &size));
        printf("serialize=%d\n", api.serialize(a, state, buffer, sizeof buffer));
        copy = state;
        printf("free=%d\n", api.free_state(a, &state));
        printf("free_cleared=%d\n", state == NULL);
        printf("free_null=%d\n", api.free_state(a, &state));    /* *FMUstate NULL: ignored (FMI 3.0 2.2.7.4) */
        printf("free_no_pointer=%d\n", api.free_state(a, NULL)); /* no pointer at all: ignored too */
        fflush(stdout);
        /* the freed state again: through the host's copy, and where its variable's address belongs */
        printf("double_free=%d\n", api.free_state(a, &copy));
        printf("freed_as_address_free=%d\n", api.free_state(a, (State *)copy));
        printf("freed_as_address_get=%d\n", api.get_state(a, (State *)copy));
        printf("freed_as_address_deserialize=%d\n", api.deserialize(a, buffer, size, (State *)copy));
        printf("freed_set=%d\n", api.set_state(a, copy));
        printf("freed_size=%d\n", api.state_size(a, copy, &size));
        printf("freed_serialize=%d\n", api.serialize(a, copy, buffer, sizeof buffer));
        printf("freed_get_into=%d\n", api.get_state(a, &copy));
        fflush(stdout);
        /* a new state: the freed one's slot is reused, its old handle still refused */
        printf("get_again=%d\n", api.get_state(a, &state));
        printf("old_handle_set=%d\n", api.set_state(a, copy));
        printf("new_handle_set=%d\n", api.set_state(a, state));
        /* garbage: a value the FMU never gave, in the host's variable and as a handle */
        garbage = (State)(uintptr_t)0x7f00deadbee0u;
        printf("garbage_set=%d\n", api.set_state(a, garbage));
        printf("garbage_size=%d\n", api.state_size(a, garbage, &size));
        printf("garbage_free=%d\n", api.free_state(a, &garbage));
        printf("garbage_get_into=%d\n", api.get_state(a, &garbage));
        /* a misaligned address for the state variable: never read */
        printf("misaligned_free=%d\n", api.free_state(a, (State *)(uintptr_t)0x7f00deadbee3u));
        printf("misaligned_get=%d\n", api.get_state(a, (State *)(uintptr_t)0x7f00deadbee3u));
        printf("still_good_set=%d\n", api.set_state(a, state));
        printf("last_free=%d\n", api.free_state(a, &state));
        fflush(stdout);
    }
    api.free_instance(a);
    printf("done\n");
    return 0;
}
