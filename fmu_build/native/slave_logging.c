/*
 * slave_logging.c -- what the core says to the host: messages through the entry file's wrapper of
 * the host's logger, filtered by SetDebugLogging (errors always pass); the slave's log queue,
 * drained after every call; a pending Python exception, with its traceback.
 */
#include "slave_internal.h"

/* ------------------------------------------------------------------------------------------ */
/* Logging                                                                                    */
/* ------------------------------------------------------------------------------------------ */
void slave_host_log(const Instance *s, LayerStatus status, const char *category, const char *message)
{
    s->logger(s->host, s->instance_name, status, category != NULL ? category : "", message != NULL ? message : "");
}

static const char *status_category(LayerStatus status)
{
    switch (status) {
    case LAYER_WARNING: return "logStatusWarning";
    case LAYER_DISCARD: return "logStatusDiscard";
    case LAYER_ERROR: return "logStatusError";
    case LAYER_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static int category_allowed(const Instance *s, const char *category)
{
    size_t i;
    if (s->all_categories || s->n_categories == 0) return 1;
    if (category == NULL) return 0;
    for (i = 0; i < s->n_categories; ++i) {
        if (strcmp(s->categories[i], category) == 0) return 1;
    }
    return 0;
}

/* Errors always reach the host (a bad input must say which variable and value, whatever the
 * debug-logging settings); other messages follow fmi2SetDebugLogging / loggingOn. */
static void instance_log(const Instance *s, LayerStatus status, const char *category, const char *message)
{
    if (category == NULL || category[0] == '\0') category = status_category(status);
    if (status >= LAYER_ERROR || (s->logging_on && category_allowed(s, category))) {
        slave_host_log(s, status, category, message);
    }
}

void slave_instance_logf(const Instance *s, LayerStatus status, const char *fmt, ...)
{
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    instance_log(s, status, NULL, buf);
}

/* Logs the pending Python exception (type, message and traceback) as an LAYER_ERROR message and
 * clears it. */
void slave_log_python_exception(const Instance *s, const char *function, const char *what)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    PyObject *module = NULL, *format = NULL, *lines = NULL, *sep = NULL, *text = NULL;
    const char *utf8 = NULL;
    char *buf;
    size_t size;

    if (slave_py.PyErr_Occurred() == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: %s failed without a Python exception", function, what);
        return;
    }
    slave_py.PyErr_Fetch(&type, &value, &tb);
    slave_py.PyErr_NormalizeException(&type, &value, &tb);
    module = slave_py.PyImport_ImportModule("traceback");
    if (module != NULL) format = slave_py.PyObject_GetAttrString(module, "format_exception");
    if (format != NULL) {
        PyObject *args[3];
        args[0] = type != NULL ? type : slave_py.None;
        args[1] = value != NULL ? value : slave_py.None;
        args[2] = tb != NULL ? tb : slave_py.None;
        lines = slave_call_python(format, args, 3);
    }
    if (lines != NULL) sep = slave_py.PyUnicode_FromString("");
    if (sep != NULL) text = slave_py.PyUnicode_Join(sep, lines);
    if (text == NULL && value != NULL) {
        slave_py.PyErr_Clear();
        text = slave_py.PyObject_Str(value);
    }
    if (text != NULL) utf8 = slave_py.PyUnicode_AsUTF8(text);
    if (utf8 == NULL) utf8 = "(the exception cannot be shown)";
    slave_py.PyErr_Clear();
    size = strlen(function) + strlen(what) + strlen(utf8) + 32;
    buf = malloc(size);
    if (buf != NULL) {
        snprintf(buf, size, "%s: %s raised %s", function, what, utf8);
        /* the traceback ends with a newline: drop it */
        while (size > 0 && strlen(buf) > 0 && buf[strlen(buf) - 1] == '\n') buf[strlen(buf) - 1] = '\0';
        instance_log(s, LAYER_ERROR, "logStatusError", buf);
        free(buf);
    } else {
        instance_log(s, LAYER_ERROR, "logStatusError", utf8);
    }
    slave_decref(text);
    slave_decref(sep);
    slave_decref(lines);
    slave_decref(format);
    slave_decref(module);
    slave_decref(type);
    slave_decref(value);
    slave_decref(tb);
}

/* Forwards the messages the slave queued (pythonfmu's LogMsg: status, category, msg) and empties
 * the queue; returns the worst status among them. */
LayerStatus slave_drain_log_queue(Instance *s)
{
    Py_ssize_t n, i;
    LayerStatus worst = LAYER_OK;
    if (s->log_queue == NULL) return LAYER_OK;
    n = slave_py.PyList_Size(s->log_queue);
    if (n <= 0) {
        if (n < 0) slave_py.PyErr_Clear();
        return LAYER_OK;
    }
    for (i = 0; i < n; ++i) {
        PyObject *item = slave_py.PyList_GetItem(s->log_queue, i); /* borrowed */
        PyObject *status_obj = item ? slave_py.PyObject_GetAttrString(item, "status") : NULL;
        PyObject *category_obj = item ? slave_py.PyObject_GetAttrString(item, "category") : NULL;
        PyObject *msg_obj = item ? slave_py.PyObject_GetAttrString(item, "msg") : NULL;
        PyObject *msg_str = msg_obj ? slave_py.PyObject_Str(msg_obj) : NULL;
        long status = status_obj ? slave_py.PyLong_AsLong(status_obj) : (long)LAYER_ERROR;
        const char *category =
            (category_obj != NULL && category_obj != slave_py.None) ? slave_py.PyUnicode_AsUTF8(category_obj) : NULL;
        const char *msg = msg_str ? slave_py.PyUnicode_AsUTF8(msg_str) : NULL;
        if (slave_py.PyErr_Occurred() != NULL) slave_py.PyErr_Clear();
        if (status < LAYER_OK || status > LAYER_FATAL) status = LAYER_ERROR;
        if ((LayerStatus)status > worst) worst = (LayerStatus)status;
        instance_log(s, (LayerStatus)status, category, msg != NULL ? msg : "(a log message that cannot be shown)");
        slave_decref(msg_str);
        slave_decref(msg_obj);
        slave_decref(category_obj);
        slave_decref(status_obj);
    }
    if (slave_py.PyList_SetSlice(s->log_queue, 0, n, NULL) != 0) slave_py.PyErr_Clear();
    return worst;
}

void layer_logf(void *c, LayerStatus status, const char *fmt, ...)
{
    Instance *s = slave_as_instance(c);
    char buf[4096];
    va_list ap;
    if (s == NULL) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    instance_log(s, status, NULL, buf);
}

void slave_free_categories(Instance *s)
{
    size_t i;
    for (i = 0; i < s->n_categories; ++i) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

LayerStatus layer_set_debug_logging(void *c, const char *function, int loggingOn, size_t nCategories,
                                    const char *const categories[])
{
    size_t i, k;
    PyObject *known = NULL, *keys = NULL;
    ENTER(c, function, 1);
    slave_free_categories(s);
    s->logging_on = loggingOn ? 1 : 0;
    s->all_categories = nCategories == 0;
    if (nCategories > 0 && categories == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL categories array for %zu categories", function, nCategories);
        s->all_categories = 1;
        status = LAYER_ERROR;
        LEAVE();
    }
    /* the categories the slave declares (pythonfmu's log_categories, the modelDescription's) */
    known = slave_py.PyObject_GetAttrString(s->slave, "log_categories");
    if (known != NULL) keys = slave_py.PyDict_Keys(known);
    if (keys == NULL) slave_py.PyErr_Clear();
    s->categories = calloc(nCategories > 0 ? nCategories : 1, sizeof *s->categories);
    for (i = 0; s->categories != NULL && i < nCategories; ++i) {
        int declared = keys == NULL; /* a slave without log_categories: take the host's word */
        const char *name = categories[i];
        if (name == NULL) continue;
        if (keys != NULL) {
            Py_ssize_t n = slave_py.PyList_Size(keys);
            for (k = 0; k < (size_t)(n > 0 ? n : 0); ++k) {
                const char *key = slave_py.PyUnicode_AsUTF8(slave_py.PyList_GetItem(keys, (Py_ssize_t)k));
                if (key != NULL && strcmp(key, name) == 0) declared = 1;
            }
            if (slave_py.PyErr_Occurred() != NULL) slave_py.PyErr_Clear();
        }
        if (!declared) {
            slave_instance_logf(s, LAYER_WARNING, "%s: unknown log category '%s' ignored", function, name);
            status = LAYER_WARNING;
            continue;
        }
        if (strcmp(name, "logAll") == 0) s->all_categories = 1;
        s->categories[s->n_categories] = strdup(name);
        if (s->categories[s->n_categories] != NULL) s->n_categories++;
    }
    /* only unknown categories: let nothing but errors through, as the host asked for a filter */
    if (nCategories > 0 && s->n_categories == 0 && !s->all_categories) s->logging_on = 0;
    slave_decref(keys);
    slave_decref(known);
    LEAVE();
}

LayerStatus layer_unsupported(void *c, const char *function, const char *why)
{
    Instance *s = slave_as_instance(c);
    if (s == NULL) return LAYER_ERROR;
    slave_instance_logf(s, LAYER_ERROR, "%s is not supported: %s", function, why);
    return LAYER_ERROR;
}
