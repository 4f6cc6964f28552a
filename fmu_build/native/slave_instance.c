/*
 * slave_instance.c -- an instance made and freed: the resource folder from the host's URI or path,
 * the slave's module (resources/slavemodule.txt) and class (named like this library's file), FMI
 * 3.0's independent variable, the Python runtime started. The core's _WIN32 parts but the exports
 * are here: own file name, pinning, resource URI.
 */
#include "slave_internal.h"

#ifdef _WIN32
#include <windows.h> /* the win64 build: GetModuleHandleEx, GetModuleFileName (model_identifier) */
#else
#include <dlfcn.h>
#endif

#include "python_runtime.h"

/* ------------------------------------------------------------------------------------------ */
/* Instances                                                                                  */
/* ------------------------------------------------------------------------------------------ */

/* "file:///a%20b/resources/" -> "/a b/resources"; NULL if it is not a local file URI or path.
 * A plain path is percent-decoded too unless is_path (FMI 3.0 gives a path, FMI 2.0 a URI). */
static char *resource_path(const char *uri, int is_path)
{
    const char *p = uri;
    char *out, *o;
    int decode = 1;
    if (uri == NULL) return NULL;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else decode = !is_path; /* a plain path (checked below) */
#ifdef _WIN32
    /* file:///C:/dir -> C:/dir; a plain C:\dir or C:/dir is a path already */
    if (p[0] == '/' && p[1] != '\0' && p[2] == ':') ++p;
    else if (!(p[0] != '\0' && p[1] == ':') && p[0] != '/' && p[0] != '\\') return NULL;
#else
    if (p[0] != '/') return NULL;
#endif
    out = malloc(strlen(p) + 1);
    if (out == NULL) return NULL;
    for (o = out; *p; ++p) {
        unsigned hex;
        if (decode && p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &hex) == 1) {
            *o++ = (char)hex;
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    while (o > out + 1 && o[-1] == '/') *--o = '\0';
    return out;
}

/* This library's model identifier: its file name without ".so" (".dll"). */
static int model_identifier(char *out, size_t size)
{
    const char *base, *dot;
#ifdef _WIN32
    /* PIN: the DLL stays loaded after FreeLibrary, as -z nodelete does on Linux (header). */
    HMODULE self = NULL;
    char file_name[MAX_PATH];
    const char *p;
    if (!GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_PIN,
                            (LPCSTR)(void *)&model_identifier, &self) ||
        GetModuleFileNameA(self, file_name, sizeof file_name) == 0)
        return -1;
    for (base = p = file_name; *p; ++p)
        if (*p == '\\' || *p == '/') base = p + 1;
    dot = strrchr(base, '.');
#else
    Dl_info info;
    memset(&info, 0, sizeof info);
    if (dladdr((const void *)&model_identifier, &info) == 0 || info.dli_fname == NULL) return -1;
    base = strrchr(info.dli_fname, '/');
    base = base ? base + 1 : info.dli_fname;
    dot = strstr(base, ".so");
#endif
    if (dot == NULL) dot = base + strlen(base);
    if ((size_t)(dot - base) + 1 > size) return -1;
    memcpy(out, base, (size_t)(dot - base));
    out[dot - base] = '\0';
    return 0;
}

/* The first line of resources/slavemodule.txt, trimmed. */
static int slave_module_name(const char *resources, char *out, size_t size)
{
    char path[PATH_MAX];
    FILE *f;
    size_t n;
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    f = fopen(path, "r");
    if (f == NULL) return -1;
    if (fgets(out, (int)size, f) == NULL) out[0] = '\0';
    fclose(f);
    n = strlen(out);
    while (n > 0 && (out[n - 1] == '\n' || out[n - 1] == '\r' || out[n - 1] == ' ')) out[--n] = '\0';
    return n > 0 ? 0 : -1;
}

static void free_instance_memory(Instance *s)
{
    s->magic = 0;
    slave_free_strings(s);
    slave_free_categories(s);
    free(s->instance_name);
    free(s->resources);
    free(s->unusable);
    free(s->slots);
    free(s->host);
    free(s);
}

/* The independent variable named by resources/<file>: "<valueReference> <name>". 0, or -1. */
static int read_independent_variable(Instance *s, const char *file)
{
    char path[PATH_MAX];
    unsigned vr;
    int ok;
    FILE *f;
    snprintf(path, sizeof path, "%s/%s", s->resources, file);
    f = fopen(path, "r");
    if (f == NULL) return -1;
    ok = fscanf(f, "%u %63s", &vr, s->time_name) == 2;
    fclose(f);
    if (!ok) return -1;
    s->time_vr = vr;
    s->serves_time = 1;
    return 0;
}

/* Imports the slave module and finds the class; 0, or -1 after logging why. */
static int load_slave_class(Instance *s, const char *function)
{
    char module_name[512], class_name[512];
    PyObject *sys = NULL, *path = NULL, *entry = NULL, *module = NULL;
    int rc = -1, present;

    if (model_identifier(class_name, sizeof class_name) != 0) {
        slave_instance_logf(s, LAYER_ERROR, "%s: cannot find the file name of this library (dladdr)", function);
        return -1;
    }
    if (slave_module_name(s->resources, module_name, sizeof module_name) != 0) {
        slave_instance_logf(s, LAYER_ERROR, "%s: cannot read the slave module's name from %s/slavemodule.txt", function,
                            s->resources);
        return -1;
    }
    sys = slave_py.PyImport_ImportModule("sys");
    if (sys != NULL) path = slave_py.PyObject_GetAttrString(sys, "path");
    if (path != NULL) entry = slave_py.PyUnicode_FromString(s->resources);
    if (entry == NULL) {
        slave_log_python_exception(s, function, "sys.path");
        goto done;
    }
    present = slave_py.PySequence_Contains(path, entry);
    if (present == 0 && slave_py.PyList_Insert(path, 0, entry) != 0) present = -1;
    if (present < 0) {
        slave_log_python_exception(s, function, "sys.path.insert");
        goto done;
    }
    module = slave_py.PyImport_ImportModule(module_name);
    if (module == NULL) {
        char what[600];
        snprintf(what, sizeof what, "import %s", module_name);
        slave_log_python_exception(s, function, what);
        goto done;
    }
    s->cls = slave_py.PyObject_GetAttrString(module, class_name);
    if (s->cls == NULL) {
        slave_py.PyErr_Clear();
        slave_instance_logf(s, LAYER_ERROR, "%s: module %s (%s) has no class %s (the model identifier)", function,
                            module_name, s->resources, class_name);
        goto done;
    }
    rc = 0;
done:
    slave_decref(module);
    slave_decref(entry);
    slave_decref(path);
    slave_decref(sys);
    return rc;
}


void *layer_instantiate(const LayerInstantiation *args)
{
    char message[8192];
    Instance *s;
    PyGILState_STATE gil;
    int ok;
    const char *function = args->function;

    s = calloc(1, sizeof *s);
    if (s == NULL) {
        args->logger(args->host, args->instance_name, LAYER_ERROR, "logStatusError", "out of memory");
        free(args->host);
        return NULL;
    }
    s->magic = INSTANCE_MAGIC;
    {
        static uint32_t instances_made; /* in the handles of each instance's states */
        s->serial = __atomic_add_fetch(&instances_made, 1, __ATOMIC_RELAXED) & ((1u << STATE_SERIAL_BITS) - 1);
    }
    s->first_free = NO_FREE_SLOT;
    s->logger = args->logger;
    s->host = args->host;
    s->instance_name = strdup(args->instance_name != NULL ? args->instance_name : "");
    s->resources = resource_path(args->resource_location, args->resource_location_is_path);
    s->visible = args->visible ? 1 : 0;
    s->logging_on = args->logging_on ? 1 : 0;
    s->last_step_status = LAYER_OK;
    s->model_exchange = args->model_exchange ? 1 : 0;
    if (s->instance_name == NULL) {
        args->logger(args->host, args->instance_name, LAYER_ERROR, "logStatusError", "out of memory");
        free_instance_memory(s);
        return NULL;
    }
    if (s->resources == NULL) {
        const char *where = args->resource_location;
        slave_instance_logf(s, LAYER_ERROR, "%s: %s %s%s%s is not a local file %s", function, args->resource_argument,
                            where ? "'" : "", where ? where : "NULL", where ? "'" : "",
                            args->resource_location_is_path ? "path" : "URI");
        free_instance_memory(s);
        return NULL;
    }
    if (args->independent_variable_file != NULL && read_independent_variable(s, args->independent_variable_file) != 0) {
        slave_instance_logf(s, LAYER_ERROR, "%s: cannot read the independent variable (\"<valueReference> <name>\") "
                            "from %s/%s", function, s->resources, args->independent_variable_file);
        free_instance_memory(s);
        return NULL;
    }
    message[0] = '\0';
    if (hydroarm_python_ensure(message, sizeof message) != 0 ||
        slave_resolve_python_api(message, sizeof message) != 0) {
        slave_instance_logf(s, LAYER_ERROR, "%s: %s", function, message);
        free_instance_memory(s);
        return NULL;
    }
    gil = slave_py.PyGILState_Ensure();
    ok = load_slave_class(s, function) == 0;
    if (ok) {
        s->slave = slave_construct_slave(s);
        if (s->slave == NULL) {
            slave_log_python_exception(s, function, "the slave's constructor");
            ok = 0;
        }
    }
    if (ok && slave_bind_methods(s) != 0) {
        slave_log_python_exception(s, function, "looking up the slave's methods");
        ok = 0;
    }
    /* a constructor that logged an error has refused the instance */
    if (ok && slave_drain_log_queue(s) >= LAYER_ERROR) ok = 0;
    if (ok && s->model_exchange && !slave_py.PyObject_HasAttrString(s->slave, "fmi2_me_plan")) {
        /* the words of the FMUs without Model Exchange before it existed (tests/test_fmi3.py) */
        slave_instance_logf(s, LAYER_ERROR, "%s: this FMU supports co-simulation only", function);
        ok = 0;
    }
    if (ok && !s->model_exchange && slave_py.PyObject_HasAttrString(s->slave, "model_exchange_only")) {
        slave_instance_logf(s, LAYER_ERROR, "%s: this FMU provides Model Exchange only, not co-simulation", function);
        ok = 0;
    }
    if (!ok) {
        slave_clear_methods(s);
        slave_decref(s->slave);
        slave_decref(s->cls);
        slave_py.PyGILState_Release(gil);
        free_instance_memory(s);
        return NULL;
    }
    slave_py.PyGILState_Release(gil);
    return s;
}


void layer_free_instance(void *c)
{
    Instance *s = slave_as_instance(c);
    unsigned i;
    size_t k;
    if (s == NULL) return;
    if (slave_py.Py_IsInitialized()) {
        PyGILState_STATE gil = slave_py.PyGILState_Ensure();
        slave_drain_log_queue(s);
        slave_me_clear(s);
        slave_clear_methods(s);
        slave_decref(s->slave);
        slave_decref(s->cls);
        for (i = 0; i < VR_CACHE_SIZE; ++i) slave_decref(s->vr_cache[i].tuple); /* readers: slave_clear_methods */
        /* the states the host did not free die with their instance (their slots: free_instance_memory) */
        for (k = 0; k < s->n_slots; ++k) {
            slave_decref(s->slots[k].state);
            slave_decref(s->slots[k].serialized);
        }
        slave_py.PyGILState_Release(gil);
    } /* else their Python objects went with Python */
    for (i = 0; i < VR_CACHE_SIZE; ++i) free(s->vr_cache[i].vrs);
    free_instance_memory(s);
}

int layer_is_instance(void *c) { return slave_as_instance(c) != NULL; }

int layer_is_model_exchange(void *c)
{
    Instance *s = slave_as_instance(c);
    return s != NULL && s->model_exchange;
}
