/*
 * slave_states.c -- the FMU states: a table of slots per instance, handles that are numbers and
 * never dereferenced (LayerState, slave_internal.h); get, set and free, and the serialized form,
 * which carries the layer's time and phase before the slave's bytes.
 */
#include "slave_internal.h"

/* ------------------------------------------------------------------------------------------ */
/* FMU states: a table of slots, handles that are numbers (see LayerState)                    */
/* ------------------------------------------------------------------------------------------ */
static LayerStateHandle state_handle(const Instance *s, uint32_t slot)
{
    uint64_t word = ((uint64_t)s->serial << (64 - STATE_SERIAL_BITS)) |
                    ((uint64_t)s->slots[slot].generation << (STATE_SLOT_BITS + STATE_TAG_BITS)) |
                    ((uint64_t)slot << STATE_TAG_BITS) | STATE_TAG;
    return (LayerStateHandle)(uintptr_t)word;
}

typedef enum {
    HANDLE_FOREIGN, /* not a handle of this instance: another instance's, or any other value */
    HANDLE_FREED,   /* a handle of this instance whose state was freed */
    HANDLE_LIVE
} HandleKind;

/* What handle is, from its value alone (it is never read through); *slot for HANDLE_LIVE. */
static HandleKind handle_kind(const Instance *s, const void *handle, uint32_t *slot)
{
    uint64_t word = (uint64_t)(uintptr_t)handle;
    uint32_t k = (uint32_t)(word >> STATE_TAG_BITS) & (MAX_LIVE_STATES - 1);
    uint32_t generation = (uint32_t)(word >> (STATE_SLOT_BITS + STATE_TAG_BITS)) & ((1u << STATE_GENERATION_BITS) - 1);
    if ((word & ((1u << STATE_TAG_BITS) - 1)) != STATE_TAG || (uint32_t)(word >> (64 - STATE_SERIAL_BITS)) != s->serial ||
        k >= s->n_slots)
        return HANDLE_FOREIGN;
    if (s->slots[k].state == NULL || s->slots[k].generation != generation) return HANDLE_FREED;
    if (slot != NULL) *slot = k;
    return HANDLE_LIVE;
}

/* Could p be the address of the host's FMU-state variable? Such a variable is pointer-aligned;
 * our handles, and other misaligned values, are not: those are never read through. */
static int may_be_state_variable(const void *p)
{
    return ((uintptr_t)p & ((1u << STATE_TAG_BITS) - 1)) == 0;
}

/* Logs why handle is no live state of this instance. */
static void log_not_live(const Instance *s, const char *function, const void *handle, HandleKind kind)
{
    if (kind == HANDLE_FREED) {
        slave_instance_logf(s, LAYER_ERROR, "%s: %p is not an FMU state of this FMU instance any more: it was freed",
                            function, handle);
    } else {
        slave_instance_logf(s, LAYER_ERROR,
                            "%s: %p is not an FMU state of this FMU instance (another instance's, or no state at all)",
                            function, handle);
    }
}

static LayerState *live_state(Instance *s, LayerStateHandle handle, const char *function)
{
    uint32_t k;
    HandleKind kind = handle_kind(s, handle, &k);
    if (kind != HANDLE_LIVE) {
        log_not_live(s, function, handle, kind);
        return NULL;
    }
    return &s->slots[k];
}

/* Frees the state of slot k: its old handles now say "freed" (the generation moves on). */
static void forget_state(Instance *s, uint32_t k)
{
    LayerState *st = &s->slots[k];
    slave_decref(st->state);
    slave_decref(st->serialized);
    st->state = st->serialized = NULL;
    st->generation = (st->generation + 1) & ((1u << STATE_GENERATION_BITS) - 1);
    st->next_free = s->first_free;
    s->first_free = k;
}

/* A free slot, the table grown if none is; NO_FREE_SLOT when MAX_LIVE_STATES are live or memory
 * is out (logged). */
static uint32_t take_free_slot(Instance *s, const char *function)
{
    uint32_t k;
    if (s->first_free == NO_FREE_SLOT) {
        if (s->n_slots == MAX_LIVE_STATES) {
            slave_instance_logf(s, LAYER_ERROR, "%s: this FMU instance already holds %u live FMU states, its most; "
                                "free some first", function, MAX_LIVE_STATES);
            return NO_FREE_SLOT;
        }
        if (s->n_slots == s->slots_capacity) {
            uint32_t capacity = s->slots_capacity ? 2 * s->slots_capacity : 8;
            LayerState *grown = realloc(s->slots, capacity * sizeof *grown);
            if (grown == NULL) {
                slave_instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
                return NO_FREE_SLOT;
            }
            s->slots = grown;
            s->slots_capacity = capacity;
        }
        memset(&s->slots[s->n_slots], 0, sizeof *s->slots);
        s->slots[s->n_slots].next_free = NO_FREE_SLOT;
        s->first_free = s->n_slots++;
    }
    k = s->first_free;
    s->first_free = s->slots[k].next_free;
    return k;
}

/* *target = a new state holding object (consumed) taken at time in phase, or the live state already there
 * reused (FMI 2.0 and 3.0: a non-NULL *FMUstate is overwritten). target is read only when it may
 * be the address of the host's state variable (may_be_state_variable). */
static LayerStatus store_state(Instance *s, LayerStateHandle *target, PyObject *object, double time, int phase,
                               const char *function)
{
    LayerState *st;
    uint32_t k;
    HandleKind kind = handle_kind(s, target, NULL);
    if (!may_be_state_variable(target)) {
        if (kind == HANDLE_LIVE) { /* the host passed a state where the address of its state variable belongs */
            slave_instance_logf(s, LAYER_ERROR, "%s: given the FMU state %p itself where the address of an FMU state "
                                "variable belongs (pass &state)", function, (void *)target);
        } else {
            slave_instance_logf(s, LAYER_ERROR, "%s: %p is not the address of an FMU state variable (%s; pass &state)",
                                function, (void *)target, kind == HANDLE_FREED ? "a freed FMU state of this instance"
                                                                               : "misaligned for one");
        }
        slave_decref(object);
        return LAYER_ERROR;
    }
    if (*target != NULL) {
        st = live_state(s, *target, function);
        if (st == NULL) {
            slave_instance_logf(s, LAYER_ERROR, "%s: *FMUstate must be NULL or a live FMU state of this instance",
                                function);
            slave_decref(object);
            return LAYER_ERROR;
        }
    } else {
        k = take_free_slot(s, function);
        if (k == NO_FREE_SLOT) {
            slave_decref(object);
            return LAYER_ERROR;
        }
        st = &s->slots[k];
        *target = state_handle(s, k);
    }
    slave_decref(st->state);
    slave_decref(st->serialized);
    st->state = object;
    st->serialized = NULL;
    st->time = time;
    st->phase = phase;
    return LAYER_OK;
}

LayerStatus layer_get_state(void *c, const char *function, LayerStateHandle *state)
{
    PyObject *object;
    ENTER(c, function, 0);
    if (state == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL FMUstate pointer", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    object = slave_call_python(s->methods[M_GET_STATE], NULL, 0);
    slave_drain_log_queue(s);
    if (object == NULL) {
        slave_log_python_exception(s, function, SLAVE_METHODS[M_GET_STATE].protocol);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = store_state(s, state, object, s->last_successful_time, s->phase, function);
    LEAVE();
}

LayerStatus layer_set_state(void *c, const char *function, LayerStateHandle state)
{
    LayerState *st;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    status = slave_finish_call(s, M_SET_STATE, slave_call_python(s->methods[M_SET_STATE], &st->state, 1), function);
    if (status <= LAYER_WARNING) {
        s->terminated = 0;
        s->last_successful_time = st->time; /* the time is part of the state (fmi3GetFloat64 of time) */
        s->phase = st->phase;
        s->me_outputs_stale = 1;
    }
    LEAVE();
}

LayerStatus layer_free_state(void *c, const char *function, LayerStateHandle *state)
{
    uint32_t k;
    HandleKind kind;
    ENTER(c, function, 1);
    if (state == NULL) LEAVE(); /* nothing to free */
    if (!may_be_state_variable(state)) {
        kind = handle_kind(s, state, &k);
        if (kind == HANDLE_LIVE) {
            /* The host passed the state, not its address: plainly a mistake with one meaning. Free
             * it (its variable cannot be set to NULL: the host still holds a copy, which now says
             * "freed"), and say so whatever the debug-logging settings: a bug of the host's to fix. */
            char warning[512];
            snprintf(warning, sizeof warning, "%s: given the FMU state %p itself instead of its address; freed it, "
                     "but the host's variable still holds the freed handle (pass &state)", function, (void *)state);
            slave_host_log(s, LAYER_WARNING, "logStatusWarning", warning);
            forget_state(s, k);
            status = LAYER_WARNING;
        } else {
            slave_instance_logf(s, LAYER_ERROR, "%s: %p is not the address of an FMU state variable (%s; pass &state); "
                                "nothing freed", function, (void *)state,
                                kind == HANDLE_FREED ? "a freed FMU state of this instance" : "misaligned for one");
            status = LAYER_ERROR;
        }
        LEAVE();
    }
    if (*state == NULL) LEAVE(); /* nothing to free */
    kind = handle_kind(s, *state, &k);
    if (kind != HANDLE_LIVE) {
        log_not_live(s, function, *state, kind);
        status = LAYER_ERROR;
        LEAVE();
    }
    forget_state(s, k);
    *state = NULL;
    LEAVE();
}

/* A serialized state is a header, the state's time (a double) and Phase (an int64), in this
 * machine's byte order (a state is for the same FMU on the same platform), then the slave's bytes. */
#define SERIALIZED_HEADER_BYTES (sizeof(double) + sizeof(int64_t))

/* The slave's serialized bytes of a state, computed once per state (size, then serialize). Borrowed. */
static PyObject *serialized(Instance *s, LayerState *st, const char *function, char **data, Py_ssize_t *size)
{
    if (st->serialized == NULL) {
        PyObject *bytes = slave_call_python(s->methods[M_STATE_TO_BYTES], &st->state, 1);
        slave_drain_log_queue(s);
        if (bytes == NULL) {
            slave_log_python_exception(s, function, SLAVE_METHODS[M_STATE_TO_BYTES].protocol);
            return NULL;
        }
        st->serialized = bytes;
    }
    if (slave_py.PyBytes_AsStringAndSize(st->serialized, data, size) != 0) {
        slave_log_python_exception(s, function, "reading the serialized state (bytes expected)");
        slave_decref(st->serialized);
        st->serialized = NULL;
        return NULL;
    }
    return st->serialized;
}

LayerStatus layer_serialized_state_size(void *c, const char *function, LayerStateHandle state, size_t *size)
{
    LayerState *st;
    char *data;
    Py_ssize_t n;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st != NULL && size == NULL) slave_instance_logf(s, LAYER_ERROR, "%s: NULL size pointer", function);
    if (st == NULL || size == NULL || serialized(s, st, function, &data, &n) == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    *size = SERIALIZED_HEADER_BYTES + (size_t)n;
    LEAVE();
}

LayerStatus layer_serialize_state(void *c, const char *function, LayerStateHandle state, char buffer[], size_t size)
{
    LayerState *st;
    char *data;
    Py_ssize_t n;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st == NULL || serialized(s, st, function, &data, &n) == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    if (buffer == NULL || size < SERIALIZED_HEADER_BYTES + (size_t)n) {
        slave_instance_logf(s, LAYER_ERROR, "%s: buffer of %zu bytes for a state of %zu bytes", function, size,
                            SERIALIZED_HEADER_BYTES + (size_t)n);
        status = LAYER_ERROR;
        LEAVE();
    }
    {
        int64_t phase = st->phase;
        memcpy(buffer, &st->time, sizeof st->time);
        memcpy(buffer + sizeof st->time, &phase, sizeof phase);
    }
    memcpy(buffer + SERIALIZED_HEADER_BYTES, data, (size_t)n);
    LEAVE();
}

LayerStatus layer_deserialize_state(void *c, const char *function, const char buffer[], size_t size,
                                    LayerStateHandle *state)
{
    PyObject *bytes, *object;
    double time = 0.0;
    int64_t phase = -1;
    ENTER(c, function, 0);
    if (state == NULL || buffer == NULL || size > (size_t)SSIZE_MAX) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL state pointer or bad buffer", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    if (size >= SERIALIZED_HEADER_BYTES) {
        memcpy(&time, buffer, sizeof time);
        memcpy(&phase, buffer + sizeof time, sizeof phase);
    }
    if (size < SERIALIZED_HEADER_BYTES || !isfinite(time) || phase < PHASE_INSTANTIATED || phase > PHASE_TERMINATED) {
        slave_instance_logf(s, LAYER_ERROR, "%s: %zu bytes are no serialized FMU state of this FMU (a header of %zu "
                            "bytes first: a finite time and a state-machine state)", function, size,
                            SERIALIZED_HEADER_BYTES);
        status = LAYER_ERROR;
        LEAVE();
    }
    bytes = slave_py.PyBytes_FromStringAndSize(buffer + SERIALIZED_HEADER_BYTES,
                                               (Py_ssize_t)(size - SERIALIZED_HEADER_BYTES));
    object = bytes != NULL ? slave_call_python(s->methods[M_STATE_FROM_BYTES], &bytes, 1) : NULL;
    slave_drain_log_queue(s);
    slave_decref(bytes);
    if (object == NULL) {
        slave_log_python_exception(s, function, SLAVE_METHODS[M_STATE_FROM_BYTES].protocol);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = store_state(s, state, object, time, (int)phase, function);
    LEAVE();
}
