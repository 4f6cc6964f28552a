/*
 * slave_model_exchange.c -- Model Exchange: the continuous states, derivatives, event indicators
 * and the event and continuous-time modes, served from the plan the slave hands over at the exit
 * of initialization (slave_support/model_exchange.py, which declares MePlan's twin in ctypes).
 *
 * The hot calls (SetTime, SetContinuousStates, GetDerivatives, GetEventIndicators) make no Python
 * call when the plan names C functions: the states are an array the slave owns, the rates and
 * indicators the plant kernel's C functions over its constants (plant_fmu/native_kernel.py gives
 * their addresses), the two inputs read from the slave's value store. Where the plan has none, or
 * a C function sets a status (where the Python model would raise), the slave's fmi2_me_rates /
 * fmi2_me_indicators compute them, and raise with their own message. The event update
 * (fmi2_me_update) and the outputs (fmi2_me_publish, before a get after the states or inputs
 * changed) are the slave's.
 */
#include "slave_internal.h"

#define ME_PLAN_ABI 1
#define ME_MAX_STATES 16
#define ME_MAX_INDICATORS 64
#define ME_MAX_COUNTERS 4
#define ME_MAX_TERMS 4

typedef int (*MeRates)(const double *P, const double *x, double u0, double u1, double *dx);
typedef int (*MeIndicators)(const double *P, const double *x, double u0, double u1, double *dx, double *z);

struct MePlan {
    int32_t abi, n_states, n_rhs_states, n_indicators;
    double *states;
    const double *nominals;
    void *rates;
    void *indicators;
    const double *constants;
    const double *indicator_scales;
    const double *indicator_modes;
    const double *indicator_offsets;
    const double *rate_modes;
    int32_t n_counters;
    int32_t counter_terms[ME_MAX_COUNTERS];
    int32_t term_state[ME_MAX_COUNTERS * ME_MAX_TERMS];
    double term_threshold[ME_MAX_COUNTERS * ME_MAX_TERMS];
    double term_sign[ME_MAX_COUNTERS * ME_MAX_TERMS];
};

static const char *const ME_MODE_NAMES[] = {"not initialized", "in event mode", "in continuous-time mode"};

void slave_me_clear(Instance *s)
{
    size_t i;
    s->me_plan = NULL;
    slave_decref(s->me_store);
    slave_decref(s->me_input_names);
    slave_decref(s->me_plan_owner);
    s->me_store = s->me_input_names = s->me_plan_owner = NULL;
    for (i = 0; i < s->me_n_state_names; ++i) free(s->me_state_names[i]);
    free(s->me_state_names);
    s->me_state_names = NULL;
    s->me_n_state_names = 0;
    s->me_mode = ME_NOT_INITIALIZED;
}

static LayerStatus plan_error(Instance *s, const char *function, const char *why)
{
    slave_instance_logf(s, LAYER_ERROR, "%s: the slave's Model Exchange plan %s", function, why);
    slave_me_clear(s);
    return LAYER_ERROR;
}

/* After a successful exit of initialization: the plan, from the slave's fmi2_me_plan(), which
 * returns (address of the plan, the value store, the two input names, the state names). */
LayerStatus slave_me_fetch_plan(Instance *s, const char *function)
{
    PyObject *method, *result, *item;
    struct MePlan *plan;
    Py_ssize_t n, i;
    int32_t c;
    slave_me_clear(s);
    method = slave_py.PyObject_GetAttrString(s->slave, "fmi2_me_plan");
    result = method != NULL ? slave_call_python(method, NULL, 0) : NULL;
    slave_decref(method);
    slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, "fmi2_me_plan");
        return LAYER_ERROR;
    }
    if (slave_py.PyTuple_Size(result) != 4) {
        slave_py.PyErr_Clear();
        slave_decref(result);
        return plan_error(s, function, "is not (address, store, input names, state names)");
    }
    s->me_plan_owner = result;
    plan = (struct MePlan *)slave_py.PyLong_AsVoidPtr(slave_py.PyTuple_GetItem(result, 0));
    if (plan == NULL || slave_py.PyErr_Occurred() != NULL) {
        slave_py.PyErr_Clear();
        return plan_error(s, function, "has no address");
    }
    if (plan->abi != ME_PLAN_ABI) return plan_error(s, function, "speaks another ABI");
    if (plan->n_states < 1 || plan->n_states > ME_MAX_STATES || plan->n_rhs_states < 0 ||
        plan->n_rhs_states + plan->n_counters != plan->n_states || plan->n_indicators < 0 ||
        plan->n_indicators > ME_MAX_INDICATORS || plan->n_counters < 0 || plan->n_counters > ME_MAX_COUNTERS ||
        plan->states == NULL || plan->nominals == NULL || plan->indicator_scales == NULL || plan->indicator_modes == NULL ||
        plan->indicator_offsets == NULL || plan->rate_modes == NULL)
        return plan_error(s, function, "has sizes or arrays out of range");
    for (c = 0; c < plan->n_counters; ++c) {
        int32_t j;
        if (plan->counter_terms[c] < 0 || plan->counter_terms[c] > ME_MAX_TERMS)
            return plan_error(s, function, "has a counter with too many terms");
        for (j = 0; j < plan->counter_terms[c]; ++j) {
            int32_t k = plan->term_state[c * ME_MAX_TERMS + j];
            if (k < 0 || k >= plan->n_states) return plan_error(s, function, "has a counter term on no state");
        }
    }
    s->me_store = slave_py.PyTuple_GetItem(result, 1);
    s->me_input_names = slave_py.PyTuple_GetItem(result, 2);
    slave_py.Py_IncRef(s->me_store);
    slave_py.Py_IncRef(s->me_input_names);
    if (slave_py.PyTuple_Size(s->me_input_names) != 2) {
        slave_py.PyErr_Clear();
        return plan_error(s, function, "does not name two inputs");
    }
    item = slave_py.PyTuple_GetItem(result, 3);
    n = item != NULL ? slave_py.PyTuple_Size(item) : -1;
    if (n != plan->n_states) {
        slave_py.PyErr_Clear();
        return plan_error(s, function, "does not name every state");
    }
    s->me_state_names = calloc((size_t)n, sizeof *s->me_state_names);
    if (s->me_state_names == NULL) return plan_error(s, function, "(out of memory)");
    for (i = 0; i < n; ++i) {
        const char *name = slave_py.PyUnicode_AsUTF8(slave_py.PyTuple_GetItem(item, i));
        if (name == NULL) {
            slave_py.PyErr_Clear();
            return plan_error(s, function, "has a state name that is not a string");
        }
        s->me_state_names[i] = strdup(name);
        s->me_n_state_names = (size_t)i + 1;
        if (s->me_state_names[i] == NULL) return plan_error(s, function, "(out of memory)");
    }
    s->me_plan = plan;
    s->me_mode = ME_EVENT_MODE;
    s->me_outputs_stale = 0;
    return LAYER_OK;
}

/* A bit of `modes` beyond the MeModes': the call is also allowed once terminated (FMI 2.0 section
 * 3.2.3's table: the state, nominal, derivative and indicator getters are). */
#define ME_AFTER_TERMINATE (1u << 8)

/* The call may go on: an instance for Model Exchange, initialized, in one of the modes `modes`
 * (a bit per MeMode), or terminated where `modes` has ME_AFTER_TERMINATE. Else logged. */
static int me_allows(Instance *s, const char *function, unsigned modes)
{
    if (!s->model_exchange) {
        slave_instance_logf(s, LAYER_ERROR, "%s: this instance was instantiated for co-simulation", function);
        return 0;
    }
    if (s->phase == PHASE_TERMINATED && (modes & ME_AFTER_TERMINATE) && s->me_plan != NULL) return 1;
    if (s->phase == PHASE_TERMINATED) {
        slave_instance_logf(s, LAYER_ERROR, "%s is not allowed now: the instance is terminated (reset it to run again)",
                            function);
        return 0;
    }
    if (s->me_plan == NULL || !(modes & (1u << s->me_mode))) {
        slave_instance_logf(s, LAYER_ERROR, "%s is not allowed now: the instance is %s", function,
                            s->me_plan == NULL ? "not initialized (exit initialization mode first)"
                                               : ME_MODE_NAMES[s->me_mode]);
        return 0;
    }
    return 1;
}

#define ME_REQUIRE(function, modes)         \
    if (!me_allows(s, function, modes)) {   \
        status = LAYER_ERROR;               \
        LEAVE();                            \
    }
#define BOTH_MODES ((1u << ME_EVENT_MODE) | (1u << ME_CONTINUOUS_TIME))
#define GETTER_MODES (BOTH_MODES | ME_AFTER_TERMINATE)
#define CHECK_SIZE(function, n, expected, what)                                                          \
    if ((n) != (size_t)(expected)) {                                                                     \
        slave_instance_logf(s, LAYER_ERROR, "%s: %s %zu, but this FMU has %d", function, what, (size_t)(n), \
                            (int)(expected));                                                            \
        status = LAYER_ERROR;                                                                            \
        LEAVE();                                                                                         \
    }

/* The two inputs from the value store. 0, or -1 logged. */
static int me_inputs(Instance *s, const char *function, double u[2])
{
    Py_ssize_t i;
    for (i = 0; i < 2; ++i) {
        PyObject *name = slave_py.PyTuple_GetItem(s->me_input_names, i);
        PyObject *value = slave_py.PyDict_GetItemWithError(s->me_store, name); /* borrowed */
        if (value != NULL) u[i] = slave_py.PyFloat_AsDouble(value);
        if (value == NULL || slave_py.PyErr_Occurred() != NULL) {
            const char *text = slave_py.PyUnicode_AsUTF8(name);
            slave_py.PyErr_Clear();
            slave_instance_logf(s, LAYER_ERROR, "%s: the slave holds no number for the input %s", function,
                                text != NULL ? text : "?");
            return -1;
        }
    }
    return 0;
}

/* The slave's method `name`, returning a sequence of n numbers, into out. 0, or -1 logged. */
static int me_call_for_numbers(Instance *s, const char *function, const char *name, double *out, Py_ssize_t n)
{
    PyObject *method = slave_py.PyObject_GetAttrString(s->slave, name), *result, *type;
    Py_ssize_t i, got;
    int is_tuple;
    result = method != NULL ? slave_call_python(method, NULL, 0) : NULL;
    slave_decref(method);
    slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, name);
        return -1;
    }
    type = slave_py.PyObject_Type(result);
    slave_decref(type);
    is_tuple = type == slave_py.TupleType;
    got = is_tuple ? slave_py.PyTuple_Size(result) : type == slave_py.ListType ? slave_py.PyList_Size(result) : -1;
    if (got != n) {
        slave_py.PyErr_Clear();
        slave_instance_logf(s, LAYER_ERROR, "%s: %s returned %zd numbers, not %zd", function, name, got, n);
        slave_decref(result);
        return -1;
    }
    for (i = 0; i < n; ++i) {
        PyObject *item = is_tuple ? slave_py.PyTuple_GetItem(result, i) : slave_py.PyList_GetItem(result, i);
        out[i] = slave_py.PyFloat_AsDouble(item);
        if (slave_py.PyErr_Occurred() != NULL) {
            slave_log_python_exception(s, function, name);
            slave_decref(result);
            return -1;
        }
    }
    slave_decref(result);
    return 0;
}

/* Before the exit of initialization there is no plan, yet FMI 2.0 section 3.2.3 lets a host read
 * the states and event indicators in Initialization Mode and the nominals in Instantiated: the
 * slave's method `name` computes them (n of them, `which` of fmi2_me_sizes: 0 states, 1 indicators). */
static LayerStatus me_before_plan(Instance *s, const char *function, const char *name, double *out, size_t n, int which)
{
    double sizes[2];
    if (me_call_for_numbers(s, function, "fmi2_me_sizes", sizes, 2) != 0) return LAYER_ERROR;
    if (n != (size_t)sizes[which]) {
        slave_instance_logf(s, LAYER_ERROR, "%s: asked for %zu %s, but this FMU has %d", function, n,
                            which == 0 ? "states" : "event indicators", (int)sizes[which]);
        return LAYER_ERROR;
    }
    if (n > 0 && out == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu values", function, n);
        return LAYER_ERROR;
    }
    return me_call_for_numbers(s, function, name, out, (Py_ssize_t)n) == 0 ? LAYER_OK : LAYER_ERROR;
}

#define ME_BEFORE_PLAN(in_phase, name, out, n, which)                                      \
    if (s->model_exchange && s->me_plan == NULL && s->phase == (in_phase)) {             \
        status = me_before_plan(s, function, name, out, n, which);                       \
        LEAVE();                                                                         \
    }

LayerStatus layer_me_set_time(void *c, const char *function, double time)
{
    ENTER(c, function, 0);
    ME_REQUIRE(function, BOTH_MODES);
    if (!isfinite(time)) {
        slave_instance_logf(s, LAYER_ERROR, "%s: time = %.17g rejected: must be finite", function, time);
        status = LAYER_ERROR;
        LEAVE();
    }
    s->last_successful_time = time; /* FMI 3.0's time variable reads it (slave_values.c) */
    LEAVE();
}

LayerStatus layer_me_set_states(void *c, const char *function, const double x[], size_t nx)
{
    size_t i;
    ENTER(c, function, 0);
    ME_REQUIRE(function, BOTH_MODES);
    CHECK_SIZE(function, nx, s->me_plan->n_states, "given states:");
    if (nx > 0 && x == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array of %zu states", function, nx);
        status = LAYER_ERROR;
        LEAVE();
    }
    for (i = 0; i < nx; ++i) {
        if (!isfinite(x[i])) {
            slave_instance_logf(s, LAYER_ERROR, "%s: state %s = %.17g rejected: must be finite; nothing set", function,
                                s->me_state_names[i], x[i]);
            status = LAYER_ERROR;
            LEAVE();
        }
    }
    memcpy(s->me_plan->states, x, nx * sizeof *x);
    s->me_outputs_stale = 1;
    LEAVE();
}

static LayerStatus copy_out(Instance *s, const char *function, const double *from, double out[], size_t n, size_t expected,
                            const char *what)
{
    if (n != expected) {
        slave_instance_logf(s, LAYER_ERROR, "%s: asked for %zu %s, but this FMU has %zu", function, n, what, expected);
        return LAYER_ERROR;
    }
    if (n > 0 && out == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu %s", function, n, what);
        return LAYER_ERROR;
    }
    memcpy(out, from, n * sizeof *out);
    return LAYER_OK;
}

LayerStatus layer_me_get_states(void *c, const char *function, double x[], size_t nx)
{
    ENTER(c, function, 0);
    ME_BEFORE_PLAN(PHASE_INITIALIZATION, "fmi2_me_initial_states", x, nx, 0);
    ME_REQUIRE(function, GETTER_MODES);
    status = copy_out(s, function, s->me_plan->states, x, nx, (size_t)s->me_plan->n_states, "states");
    LEAVE();
}

LayerStatus layer_me_get_nominals(void *c, const char *function, double x[], size_t nx)
{
    ENTER(c, function, 0);
    ME_BEFORE_PLAN(PHASE_INSTANTIATED, "fmi2_me_nominals", x, nx, 0);
    ME_REQUIRE(function, GETTER_MODES);
    status = copy_out(s, function, s->me_plan->nominals, x, nx, (size_t)s->me_plan->n_states, "nominals");
    LEAVE();
}

/* The rates of the counters (the states after the right-hand side's): 1 while a term holds. */
static void counter_rates(const struct MePlan *plan, double *dx)
{
    int32_t c, j;
    for (c = 0; c < plan->n_counters; ++c) {
        double rate = 0.0;
        for (j = 0; j < plan->counter_terms[c]; ++j) {
            int32_t k = c * ME_MAX_TERMS + j;
            if (plan->term_sign[k] * (plan->states[plan->term_state[k]] - plan->term_threshold[k]) >= 0.0) rate = 1.0;
        }
        dx[plan->n_rhs_states + c] = rate;
    }
}

LayerStatus layer_me_get_derivatives(void *c, const char *function, double dx[], size_t nx)
{
    const struct MePlan *plan;
    double u[2], out[ME_MAX_STATES];
    size_t i;
    ENTER(c, function, 0);
    ME_REQUIRE(function, GETTER_MODES);
    plan = s->me_plan;
    CHECK_SIZE(function, nx, plan->n_states, "asked for derivatives of");
    if (nx > 0 && dx == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu derivatives", function, nx);
        status = LAYER_ERROR;
        LEAVE();
    }
    if (me_inputs(s, function, u) != 0) {
        status = LAYER_ERROR;
        LEAVE();
    }
    /* The kernel's status means Python would raise there: the slave's model then says why. */
    if (plan->rates == NULL || ((MeRates)plan->rates)(plan->constants, plan->states, u[0], u[1], out) != 0) {
        if (me_call_for_numbers(s, function, "fmi2_me_rates", out, plan->n_rhs_states) != 0) {
            status = LAYER_ERROR;
            LEAVE();
        }
    }
    counter_rates(plan, out);
    for (i = 0; i < nx; ++i) {
        double mode = plan->rate_modes[i];
        if (mode == mode) out[i] = mode; /* a state held by a mode (its rate set at the event) */
    }
    for (i = 0; i < nx; ++i) {
        if (!isfinite(out[i])) {
            slave_instance_logf(s, LAYER_ERROR, "%s: der(%s) = %.17g at t = %.17g s: the model has no finite derivative "
                                "at these states", function, s->me_state_names[i], out[i], s->last_successful_time);
            status = LAYER_ERROR;
            LEAVE();
        }
    }
    memcpy(dx, out, nx * sizeof *dx);
    LEAVE();
}

LayerStatus layer_me_get_event_indicators(void *c, const char *function, double z[], size_t nz)
{
    const struct MePlan *plan;
    double u[2], rates[ME_MAX_STATES], raw[ME_MAX_INDICATORS];
    size_t k;
    ENTER(c, function, 0);
    ME_BEFORE_PLAN(PHASE_INITIALIZATION, "fmi2_me_initial_indicators", z, nz, 1);
    ME_REQUIRE(function, GETTER_MODES);
    plan = s->me_plan;
    CHECK_SIZE(function, nz, plan->n_indicators, "asked for event indicators:");
    if (nz > 0 && z == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu event indicators", function, nz);
        status = LAYER_ERROR;
        LEAVE();
    }
    if (me_inputs(s, function, u) != 0) {
        status = LAYER_ERROR;
        LEAVE();
    }
    if (plan->indicators == NULL ||
        ((MeIndicators)plan->indicators)(plan->constants, plan->states, u[0], u[1], rates, raw) != 0) {
        if (me_call_for_numbers(s, function, "fmi2_me_indicators", raw, plan->n_indicators) != 0) {
            status = LAYER_ERROR;
            LEAVE();
        }
    }
    /* arm_model_exchange.scaled_indicators: a mode's value, else (raw - offset) / scale, +1 where not reached */
    for (k = 0; k < nz; ++k) {
        double mode = plan->indicator_modes[k];
        z[k] = mode == mode ? mode
             : raw[k] != raw[k] ? 1.0
             : (raw[k] - plan->indicator_offsets[k]) / plan->indicator_scales[k];
    }
    LEAVE();
}

LayerStatus layer_me_enter_event_mode(void *c, const char *function)
{
    ENTER(c, function, 0);
    ME_REQUIRE(function, BOTH_MODES);
    s->me_mode = ME_EVENT_MODE;
    LEAVE();
}

LayerStatus layer_me_enter_continuous_time_mode(void *c, const char *function)
{
    ENTER(c, function, 0);
    ME_REQUIRE(function, 1u << ME_EVENT_MODE);
    s->me_mode = ME_CONTINUOUS_TIME;
    LEAVE();
}

/* The event update: the slave's fmi2_me_update() -> (status, whether the states changed). */
LayerStatus layer_me_update_discrete_states(void *c, const char *function, int *states_changed)
{
    PyObject *method, *result;
    ENTER(c, function, 0);
    ME_REQUIRE(function, 1u << ME_EVENT_MODE);
    method = slave_py.PyObject_GetAttrString(s->slave, "fmi2_me_update");
    result = method != NULL ? slave_call_python(method, NULL, 0) : NULL;
    slave_decref(method);
    slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, "fmi2_me_update");
        status = LAYER_ERROR;
        LEAVE();
    }
    if (slave_py.PyTuple_Size(result) != 2) {
        slave_py.PyErr_Clear();
        slave_instance_logf(s, LAYER_ERROR, "%s: fmi2_me_update returned no (status, states changed)", function);
        status = LAYER_ERROR;
    } else {
        long code = slave_py.PyLong_AsLong(slave_py.PyTuple_GetItem(result, 0));
        int changed = slave_py.PyObject_IsTrue(slave_py.PyTuple_GetItem(result, 1));
        if (slave_py.PyErr_Occurred() != NULL || changed < 0 || code < LAYER_OK || code > LAYER_ERROR) {
            slave_py.PyErr_Clear();
            slave_instance_logf(s, LAYER_ERROR, "%s: fmi2_me_update returned no valid status", function);
            status = LAYER_ERROR;
        } else {
            status = (LayerStatus)code;
            if (states_changed != NULL) *states_changed = changed;
        }
    }
    slave_decref(result);
    s->me_outputs_stale = 1;
    LEAVE();
}

LayerStatus layer_me_completed_integrator_step(void *c, const char *function, int *enter_event_mode, int *terminate)
{
    ENTER(c, function, 0);
    ME_REQUIRE(function, 1u << ME_CONTINUOUS_TIME);
    if (enter_event_mode != NULL) *enter_event_mode = 0;
    if (terminate != NULL) *terminate = 0;
    LEAVE();
}

/* The numbers of states and indicators: the plan's, or before it the slave's fmi2_me_sizes(). */
LayerStatus layer_me_sizes(void *c, const char *function, size_t *n_states, size_t *n_indicators)
{
    double sizes[2];
    ENTER(c, function, 0);
    if (!s->model_exchange) {
        slave_instance_logf(s, LAYER_ERROR, "%s: this instance was instantiated for co-simulation", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    if (s->me_plan != NULL) {
        sizes[0] = s->me_plan->n_states;
        sizes[1] = s->me_plan->n_indicators;
    } else if (me_call_for_numbers(s, function, "fmi2_me_sizes", sizes, 2) != 0) {
        status = LAYER_ERROR;
        LEAVE();
    }
    if (n_states != NULL) *n_states = (size_t)sizes[0];
    if (n_indicators != NULL) *n_indicators = (size_t)sizes[1];
    LEAVE();
}

/* Before a get of values: the slave brings its outputs up to the current states and inputs. */
LayerStatus slave_me_publish(Instance *s, const char *function)
{
    PyObject *method, *result;
    LayerStatus status;
    if (!s->model_exchange || s->me_plan == NULL || !s->me_outputs_stale) return LAYER_OK;
    method = slave_py.PyObject_GetAttrString(s->slave, "fmi2_me_publish");
    result = method != NULL ? slave_call_python(method, NULL, 0) : NULL;
    slave_decref(method);
    status = slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, "fmi2_me_publish");
        return LAYER_ERROR;
    }
    {
        long code = slave_py.PyLong_AsLong(result);
        if (slave_py.PyErr_Occurred() != NULL) slave_py.PyErr_Clear();
        else if (code > (long)status && code <= LAYER_ERROR) status = (LayerStatus)code;
    }
    slave_decref(result);
    if (status <= LAYER_WARNING) s->me_outputs_stale = 0;
    return status;
}
