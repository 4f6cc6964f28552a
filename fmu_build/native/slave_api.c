/*
 * slave_api.c -- the CPython C API, by name: every function the core calls is looked up in the
 * loaded runtime (python_runtime.h) once per copy of this library, into slave_py; and a call of a
 * Python callable by the fastest way this CPython has.
 */
#include "slave_internal.h"

#include "python_runtime.h"

/* ------------------------------------------------------------------------------------------ */
/* The CPython C API, by name                                                                 */
/* ------------------------------------------------------------------------------------------ */
SlavePythonApi slave_py;

/* Resolves every function once per copy of this library; 0 on success, else -1 and the
 * missing name in message. */
int slave_resolve_python_api(char *message, size_t size)
{
#define NEED(field, name)                                                                      \
    do {                                                                                       \
        *(void **)(&slave_py.field) = hydroarm_python_symbol(name);                            \
        if (slave_py.field == NULL) {                                                          \
            snprintf(message, size, "the loaded Python runtime has no C-API function %s", name); \
            return -1;                                                                         \
        }                                                                                      \
    } while (0)
    if (slave_py.ready) return 0;
    NEED(Py_IsInitialized, "Py_IsInitialized");
    NEED(PyGILState_Ensure, "PyGILState_Ensure");
    NEED(PyGILState_Release, "PyGILState_Release");
    NEED(Py_IncRef, "Py_IncRef");
    NEED(Py_DecRef, "Py_DecRef");
    NEED(None, "_Py_NoneStruct");
    NEED(PyImport_ImportModule, "PyImport_ImportModule");
    NEED(PyObject_GetAttrString, "PyObject_GetAttrString");
    NEED(PyObject_HasAttrString, "PyObject_HasAttrString");
    NEED(PyObject_Call, "PyObject_Call");
    NEED(PyObject_Str, "PyObject_Str");
    NEED(PyObject_IsTrue, "PyObject_IsTrue");
    NEED(PyTuple_New, "PyTuple_New");
    NEED(PyTuple_SetItem, "PyTuple_SetItem");
    NEED(PyTuple_GetItem, "PyTuple_GetItem");
    NEED(PyTuple_Size, "PyTuple_Size");
    NEED(PyList_Size, "PyList_Size");
    NEED(PyList_GetItem, "PyList_GetItem");
    NEED(PyList_Insert, "PyList_Insert");
    NEED(PyList_SetSlice, "PyList_SetSlice");
    NEED(PySequence_Contains, "PySequence_Contains");
    NEED(PyDict_New, "PyDict_New");
    NEED(PyDict_SetItemString, "PyDict_SetItemString");
    NEED(PyDict_SetItem, "PyDict_SetItem");
    NEED(PyDict_GetItemWithError, "PyDict_GetItemWithError");
    NEED(PyDict_Keys, "PyDict_Keys");
    NEED(PyUnicode_FromString, "PyUnicode_FromString");
    NEED(PyUnicode_AsUTF8, "PyUnicode_AsUTF8");
    NEED(PyUnicode_Join, "PyUnicode_Join");
    NEED(PyFloat_FromDouble, "PyFloat_FromDouble");
    NEED(PyFloat_AsDouble, "PyFloat_AsDouble");
    NEED(PyLong_FromLong, "PyLong_FromLong");
    NEED(PyLong_FromUnsignedLong, "PyLong_FromUnsignedLong");
    NEED(PyLong_FromVoidPtr, "PyLong_FromVoidPtr");
    NEED(PyLong_AsVoidPtr, "PyLong_AsVoidPtr");
    NEED(PyLong_AsLong, "PyLong_AsLong");
    NEED(PyBool_FromLong, "PyBool_FromLong");
    NEED(PyBytes_FromStringAndSize, "PyBytes_FromStringAndSize");
    NEED(PyBytes_AsStringAndSize, "PyBytes_AsStringAndSize");
    NEED(PyErr_Occurred, "PyErr_Occurred");
    NEED(PyObject_Type, "PyObject_Type");
    NEED(TupleType, "PyTuple_Type");
    NEED(ListType, "PyList_Type");
    NEED(PyErr_Fetch, "PyErr_Fetch");
    NEED(PyErr_NormalizeException, "PyErr_NormalizeException");
    NEED(PyErr_Clear, "PyErr_Clear");
#undef NEED
    /* An exported function from 3.11 on (a static inline in 3.10): the call without an argument
     * tuple. Where it is missing, slave_call_python builds the tuple. */
    *(void **)(&slave_py.PyObject_Vectorcall) = hydroarm_python_symbol("PyObject_Vectorcall");
    slave_py.ready = 1;
    return 0;
}

/* callable(*args): a new reference, or NULL with a Python exception set. */
PyObject *slave_call_python(PyObject *callable, PyObject *const *args, size_t nargs)
{
    PyObject *tuple, *result;
    size_t i;
    if (slave_py.PyObject_Vectorcall != NULL) return slave_py.PyObject_Vectorcall(callable, args, nargs, NULL);
    tuple = slave_py.PyTuple_New((Py_ssize_t)nargs);
    if (tuple == NULL) return NULL;
    for (i = 0; i < nargs; ++i) {
        slave_py.Py_IncRef(args[i]);
        slave_py.PyTuple_SetItem(tuple, (Py_ssize_t)i, args[i]);
    }
    result = slave_py.PyObject_Call(callable, tuple, NULL);
    slave_decref(tuple);
    return result;
}
