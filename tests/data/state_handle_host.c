/*
 * state_handle_host.c -- a C host that passes every wrong kind of FMU-state handle to one of our
 * FMUs' libraries, FMI 2.0 or 3.0 (tests/test_native_shim.py, issue 20 item 4).
 *
 * usage: state_handle_host 2|3 <library.so> <resources dir>
 *
 * Two instances A and B; the wrong handles are a freed state of A, a live state of B, and a live
 * state of A passed where the address of a state variable belongs (to get, deserialize and free).
 * Prints "<case>=<status>" for each call, and "LOG status=<s> msg=<text>" for each message; a
 * crash is the failure the test looks for first (the host's exit code).
 */
#include <stdio.h>

#include "state_host.h"

int main(int argc, char **argv)
{
    StateApi api = load_state_api(argc, argv, 4, "2|3 <library.so> <resources dir>");
    Instance a = start_instance(&api, "instanceA", argv[3]), b = start_instance(&api, "instanceB", argv[3]);
    State freed = NULL, stale, of_b = NULL, live = NULL, again = NULL, copy;
    size_t size = 0;
    char buffer[65536];

    fflush(stdout);

    /* the right use, as a reference */
    printf("get=%d\n", api.get_state(a, &freed));
    printf("size=%d\n", api.state_size(a, freed, &size));
    printf("serialize=%d\n", api.serialize(a, freed, buffer, sizeof buffer));
    stale = freed;
    printf("free=%d\n", api.free_state(a, &freed));
    printf("free_cleared=%d\n", freed == NULL);
    fflush(stdout);

    /* 1. a freed state */
    printf("freed_set=%d\n", api.set_state(a, stale));
    printf("freed_size=%d\n", api.state_size(a, stale, &size));
    printf("freed_serialize=%d\n", api.serialize(a, stale, buffer, sizeof buffer));
    copy = stale;
    printf("freed_free=%d\n", api.free_state(a, &copy));
    printf("freed_get_into=%d\n", api.get_state(a, &copy)); /* *FMUstate: neither NULL nor live */
    fflush(stdout);

    /* 2. a state of another instance */
    printf("b_get=%d\n", api.get_state(b, &of_b));
    printf("other_set=%d\n", api.set_state(a, of_b));
    printf("other_size=%d\n", api.state_size(a, of_b, &size));
    printf("other_serialize=%d\n", api.serialize(a, of_b, buffer, sizeof buffer));
    copy = of_b;
    printf("other_free=%d\n", api.free_state(a, &copy));
    printf("other_still_b=%d\n", api.set_state(b, of_b));
    fflush(stdout);

    /* 3. the state where its address belongs */
    printf("a_get=%d\n", api.get_state(a, &live));
    printf("state_as_address_get=%d\n", api.get_state(a, (State *)live));
    printf("state_as_address_deserialize=%d\n", api.deserialize(a, buffer, size, (State *)live));
    printf("state_still_live=%d\n", api.set_state(a, live));
    printf("state_as_address_free=%d\n", api.free_state(a, (State *)live));
    printf("state_gone=%d\n", api.set_state(a, live));
    printf("deserialize=%d\n", api.deserialize(a, buffer, size, &again));
    printf("deserialized_set=%d\n", api.set_state(a, again));
    fflush(stdout);

    api.free_instance(a); /* `again` and B's state go with their instances */
    api.free_instance(b);
    printf("done\n");
    return 0;
}
