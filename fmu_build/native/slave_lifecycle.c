/*
 * slave_lifecycle.c -- the standard's state machine (Phase): setup, entering and leaving
 * initialization, doStep (refused past stopTime), terminate, reset, and what the last steps left.
 */
#include "slave_internal.h"

static const char *const PHASE_NAMES[] = {"instantiated (not yet initialized)", "in initialization mode",
                                          "initialized", "terminated"};

/* 1 if the instance is in phase; else 0, logged as the standard's illegal call sequence. */
static int phase_allows(Instance *s, const char *function, Phase phase)
{
    if (s->phase == (int)phase) return 1;
    slave_instance_logf(s, LAYER_ERROR, "%s is not allowed now: the instance is %s, and this call needs it %s%s",
                        function, PHASE_NAMES[s->phase], PHASE_NAMES[phase],
                        s->phase == PHASE_TERMINATED ? " (reset it to run again)" : "");
    return 0;
}

#define REQUIRE_PHASE(function, phase) \
    if (!phase_allows(s, function, phase)) { \
        status = LAYER_ERROR;                 \
        LEAVE();                              \
    }

LayerStatus layer_setup_experiment(void *c, const char *function, int toleranceDefined, double tolerance,
                                   double startTime, int stopTimeDefined, double stopTime)
{
    PyObject *args[3];
    ENTER(c, function, 0);
    REQUIRE_PHASE(function, PHASE_INSTANTIATED);
    s->stop_time_defined = stopTimeDefined ? 1 : 0;
    s->stop_time = stopTime;
    args[0] = slave_py.PyFloat_FromDouble(startTime);
    args[1] = stopTimeDefined ? slave_py.PyFloat_FromDouble(stopTime)
                              : (slave_py.Py_IncRef(slave_py.None), slave_py.None);
    args[2] = toleranceDefined ? slave_py.PyFloat_FromDouble(tolerance)
                               : (slave_py.Py_IncRef(slave_py.None), slave_py.None);
    if (args[0] == NULL || args[1] == NULL || args[2] == NULL) {
        slave_log_python_exception(s, function, "building the arguments");
        status = LAYER_ERROR;
    } else {
        status = slave_finish_call(s, M_SETUP_EXPERIMENT, slave_call_python(s->methods[M_SETUP_EXPERIMENT], args, 3),
                                   function);
    }
    slave_decref(args[0]);
    slave_decref(args[1]);
    slave_decref(args[2]);
    s->last_successful_time = startTime;
    LEAVE();
}

/* The slave's method m, allowed in phase `from`; a success moves the instance to `to` (a
 * terminate, even a failed one: FMI 3.0 2.3.1, an error in any state ends in Terminated). */
static LayerStatus call_no_args(void *c, int m, const char *function, Phase from, Phase to)
{
    ENTER(c, function, 0);
    REQUIRE_PHASE(function, from);
    status = slave_finish_call(s, m, slave_call_python(s->methods[m], NULL, 0), function);
    if (status <= LAYER_WARNING || to == PHASE_TERMINATED) s->phase = to;
    LEAVE();
}

LayerStatus layer_enter_initialization(void *c, const char *function)
{
    return call_no_args(c, M_ENTER_INITIALIZATION, function, PHASE_INSTANTIATED, PHASE_INITIALIZATION);
}

LayerStatus layer_exit_initialization(void *c, const char *function)
{
    LayerStatus status = call_no_args(c, M_EXIT_INITIALIZATION, function, PHASE_INITIALIZATION, PHASE_STEPPING);
    Instance *s = slave_as_instance(c);
    if (s != NULL && s->model_exchange && status <= LAYER_WARNING) {
        /* Model Exchange: the slave's plan, and the instance in event mode (FMI 2.0 3.2.2, FMI 3.0 3.2) */
        PyGILState_STATE gil = slave_py.PyGILState_Ensure();
        LayerStatus fetched = slave_me_fetch_plan(s, function);
        slave_py.PyGILState_Release(gil);
        if (fetched > status) status = fetched;
    }
    return status;
}

LayerStatus layer_terminate(void *c, const char *function)
{
    return call_no_args(c, M_TERMINATE, function, PHASE_STEPPING, PHASE_TERMINATED);
}

/* Why every call fails after a failed reset ("<function> failed (why); ..."). */
static void set_unusable(Instance *s, const char *function, const char *why)
{
    size_t size;
    if (s->unusable != NULL) return;
    size = strlen(function) + strlen(why) + 16;
    s->unusable = malloc(size);
    if (s->unusable != NULL) snprintf(s->unusable, size, "%s failed %s", function, why);
}

LayerStatus layer_reset(void *c, const char *function)
{
    PyObject *fresh;
    ENTER(c, function, 1);
    /* pythonfmu's reset: a new slave object from the class, with the same arguments */
    fresh = slave_construct_slave(s);
    if (fresh == NULL) {
        slave_log_python_exception(s, function, "the slave's constructor");
        set_unusable(s, function, "(the slave's constructor raised); reset again or free the instance");
        status = LAYER_ERROR;
        LEAVE();
    }
    slave_drain_log_queue(s);
    slave_me_clear(s);
    slave_clear_methods(s);
    slave_decref(s->slave);
    s->slave = fresh;
    if (slave_bind_methods(s) != 0) {
        slave_log_python_exception(s, function, "looking up the slave's methods");
        set_unusable(s, function, "(the new slave has no FMI methods)");
        status = LAYER_ERROR;
        LEAVE();
    }
    slave_drain_log_queue(s);
    free(s->unusable);
    s->unusable = NULL;
    s->last_successful_time = 0.0;
    s->last_step_status = LAYER_OK;
    s->terminated = 0;
    s->phase = PHASE_INSTANTIATED;
    s->stop_time_defined = 0;
    LEAVE();
}

/* Reference-FMUs' isClose (src/cosimulation.c): a step that ends this near stopTime ends on it.
 * (No fmax: the layer links no libm, and a C host need not have loaded it.) */
static int is_close(double a, double b)
{
    double d = a > b ? a - b : b - a, magnitude = a > -a ? a : -a, other = b > -b ? b : -b;
    if (other > magnitude) magnitude = other;
    return d <= 1e-5 || d <= 1e-5 * magnitude;
}

LayerStatus layer_do_step(void *c, const char *function, double currentCommunicationPoint,
                          double communicationStepSize)
{
    PyObject *args[2];
    double end = currentCommunicationPoint + communicationStepSize;
    ENTER(c, function, 0);
    if (s->model_exchange) {
        slave_instance_logf(s, LAYER_ERROR, "%s: this instance was instantiated for Model Exchange", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    /* before initialization the slave refuses the step itself, saying why (a failed one) */
    if (s->phase == PHASE_TERMINATED) REQUIRE_PHASE(function, PHASE_STEPPING);
    if (s->stop_time_defined && end > s->stop_time && !is_close(end, s->stop_time)) {
        /* FMI 3.0 2.3.2 (fmi3EnterInitializationMode), FMI 2.0 2.1.6: an error past stopTime */
        slave_instance_logf(s, LAYER_ERROR, "%s: the step from t = %.17g s by %.17g s ends past stopTime = %.17g s",
                            function, currentCommunicationPoint, communicationStepSize, s->stop_time);
        status = LAYER_ERROR;
        LEAVE();
    }
    args[0] = slave_py.PyFloat_FromDouble(currentCommunicationPoint);
    args[1] = slave_py.PyFloat_FromDouble(communicationStepSize);
    if (args[0] == NULL || args[1] == NULL) {
        slave_log_python_exception(s, function, "building the arguments");
        status = LAYER_ERROR;
    } else {
        status = slave_finish_call(s, M_DO_STEP, slave_call_python(s->methods[M_DO_STEP], args, 2), function);
    }
    slave_decref(args[0]);
    slave_decref(args[1]);
    s->last_step_status = status;
    if (status <= LAYER_WARNING) s->last_successful_time = end;
    if (status == LAYER_DISCARD) s->terminated = 1;
    LEAVE();
}

LayerStatus layer_step_info(void *c, double *last_successful_time, LayerStatus *last_step_status, int *terminated)
{
    Instance *s = slave_as_instance(c);
    if (s == NULL) return LAYER_ERROR;
    if (last_successful_time != NULL) *last_successful_time = s->last_successful_time;
    if (last_step_status != NULL) *last_step_status = s->last_step_status;
    if (terminated != NULL) *terminated = s->terminated;
    return LAYER_OK;
}
