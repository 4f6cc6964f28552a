/*
 * python_runtime_win32.c -- python_runtime.h on Windows: find, load and initialise a CPython.
 *
 * The Linux runtime (python_runtime.c) is POSIX throughout (dlopen, posix_spawn, sysconfig
 * probes); a Windows CPython is laid out differently and is found differently, so this is its
 * own file behind the same header, compiled into the win64 binary instead (native_shim.py).
 *
 * Order (the first usable one wins; docs/interop.md, "Windows"):
 *   0. the process already has Python (a Python host such as fmpy: python3X.dll is loaded):
 *      that one, initialised here if the host has not done it;
 *   1. %HYDROARM_PYTHON%: a python.exe (path, or a name searched on PATH), a python3X.dll, or
 *      the stable-ABI python3.dll (then the python3X.dll beside it).  When set, it is the only
 *      candidate, as on Linux;
 *   2. PEP 514's registry: HKEY_CURRENT_USER, then HKEY_LOCAL_MACHINE (64-bit view),
 *      Software\Python\PythonCore\3.13 ... 3.10\InstallPath (python.org's installers write it);
 *   3. the python.exe found on PATH.
 * A candidate directory serves when it holds python3X.dll (X = 13 .. 10) and Lib\os.py and
 * Lib\encodings\__init__.py (Py_InitializeEx aborts the process without them).
 *
 * Why python3X.dll and not python3.dll: python3.dll forwards the stable ABI of its own version
 * only, and PyUnicode_AsUTF8, which the layer uses, entered it in 3.13.  Every function the layer
 * calls is an exported function of python3X.dll from 3.10 to 3.13, looked up by name
 * (GetProcAddress), with no header and no struct layout, so one binary serves all four.
 *
 * UNTESTED with a real Windows CPython (none can be installed on the machine that builds and tests
 * this): under wine, tests/test_cross_platform.py checks that the DLL loads, exports every FMI 2.0
 * function, and that fmi2Instantiate fails cleanly (NULL, one fmi2Error log naming each candidate)
 * when no CPython is found, or when the one named is too old or has no standard library.
 */
#include "python_runtime.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>
#include <windows.h>

#define RT_PATH_MAX 1024
#include "runtime_common.h"

typedef const char* (*fp_GetVersion)(void);
typedef int (*fp_IsInitialized)(void);
typedef void (*fp_InitializeEx)(int);
typedef void* (*fp_SaveThread)(void);
typedef void (*fp_SetWide)(const wchar_t*);

static HMODULE g_handle = NULL;

static int is_file(const char* path)
{
    DWORD a = GetFileAttributesA(path);
    return path[0] != '\0' && a != INVALID_FILE_ATTRIBUTES && !(a & FILE_ATTRIBUTE_DIRECTORY);
}

static const char* base_name(const char* path)
{
    const char* b = path;
    const char* p;
    for (p = path; *p; ++p)
        if (*p == '\\' || *p == '/') b = p + 1;
    return b;
}

static void dirname_of(const char* path, char* out, size_t size)
{
    const char* b = base_name(path);
    size_t n = b > path ? (size_t)(b - path - 1) : 0;
    if (b == path) {
        snprintf(out, size, ".");
    } else {
        snprintf(out, size, "%.*s", (int)n, path);
    }
}

static int ends_with_dll(const char* s)
{
    size_t n = strlen(s);
    return n >= 4 && _stricmp(s + n - 4, ".dll") == 0;
}

static const char* system_error(DWORD code, char* buf, size_t size)
{
    DWORD n = FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, buf,
                             (DWORD)size, NULL);
    while (n > 0 && (buf[n - 1] == '\n' || buf[n - 1] == '\r' || buf[n - 1] == ' ' || buf[n - 1] == '.')) buf[--n] = '\0';
    if (n == 0) snprintf(buf, size, "error %lu", (unsigned long)code);
    return buf;
}

static FARPROC sym(HMODULE h, const char* name) { return GetProcAddress(h, name); }

/* Windows installations keep the standard library in <home>\Lib. */
static int has_stdlib(const char* home)
{
    char path[RT_PATH_MAX];
    snprintf(path, sizeof path, "%s\\Lib\\os.py", home);
    if (!is_file(path)) return 0;
    snprintf(path, sizeof path, "%s\\Lib\\encodings\\__init__.py", home);
    return is_file(path);
}

static wchar_t* widen(const char* s)
{
    int n = MultiByteToWideChar(CP_ACP, 0, s, -1, NULL, 0);
    wchar_t* w;
    if (n <= 0) return NULL;
    w = (wchar_t*)malloc(sizeof(wchar_t) * (size_t)n);
    if (w != NULL && MultiByteToWideChar(CP_ACP, 0, s, -1, w, n) <= 0) {
        free(w);
        w = NULL;
    }
    return w;
}

/* Py_SetPythonHome / Py_SetProgramName, then Py_InitializeEx(0), a host's PYTHONHOME hidden
 * meanwhile (python_runtime.c does the same, and says why). */
static int initialise(HMODULE h, const char* home, char* err, size_t errsize)
{
    fp_IsInitialized isInitialized = (fp_IsInitialized)(void*)sym(h, "Py_IsInitialized");
    fp_InitializeEx initializeEx = (fp_InitializeEx)(void*)sym(h, "Py_InitializeEx");
    fp_SaveThread saveThread = (fp_SaveThread)(void*)sym(h, "PyEval_SaveThread");
    fp_SetWide setPythonHome = (fp_SetWide)(void*)sym(h, "Py_SetPythonHome");
    fp_SetWide setProgramName = (fp_SetWide)(void*)sym(h, "Py_SetProgramName");
    char saved_home[RT_PATH_MAX];
    DWORD had_home;
    char program[RT_PATH_MAX];

    if (isInitialized == NULL || initializeEx == NULL || saveThread == NULL || sym(h, "PyGILState_Ensure") == NULL) {
        snprintf(err, errsize, "not a CPython runtime (Py_InitializeEx/PyEval_SaveThread/PyGILState_Ensure missing)");
        return -1;
    }
    if (isInitialized()) return 0;
    snprintf(program, sizeof program, "%s\\python.exe", home);
    if (setProgramName != NULL && is_file(program)) {
        wchar_t* w = widen(program);
        if (w != NULL) setProgramName(w); /* referenced for the interpreter's life: never freed */
    }
    had_home = GetEnvironmentVariableA("PYTHONHOME", saved_home, sizeof saved_home);
    if (setPythonHome != NULL) {
        wchar_t* w = widen(home);
        if (w != NULL) setPythonHome(w);
        _putenv_s("PYTHONHOME", "");
    } else {
        _putenv_s("PYTHONHOME", home);
    }
    initializeEx(0);
    _putenv_s("PYTHONHOME", had_home > 0 && had_home < sizeof saved_home ? saved_home : "");
    if (!isInitialized()) {
        snprintf(err, errsize, "Py_InitializeEx did not initialise it (home %s)", home);
        return -1;
    }
    (void)saveThread(); /* python_runtime.h: the caller does not hold the GIL afterwards */
    g_owned = 1;
    return 0;
}

/* Load python3X.dll (a full path), check it, initialise it with home = its directory. */
static int try_dll(const char* dll, char* err, size_t errsize)
{
    HMODULE h;
    fp_GetVersion getVersion;
    const char* version_text;
    unsigned version;
    char home[RT_PATH_MAX];
    char why[256];

    /* the DLL's own directory first for its dependencies (vcruntime140.dll beside it) */
    h = LoadLibraryExA(dll, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (h == NULL) {
        snprintf(err, errsize, "%s: cannot load it: %s", dll, system_error(GetLastError(), why, sizeof why));
        return -1;
    }
    getVersion = (fp_GetVersion)(void*)sym(h, "Py_GetVersion");
    if (getVersion == NULL) {
        snprintf(err, errsize, "%s: not a libpython (no Py_GetVersion)", dll);
        FreeLibrary(h);
        return -1;
    }
    version_text = getVersion();
    version = parse_version(version_text);
    if (!version_in_range(version)) {
        snprintf(err, errsize, "%s: Python %u.%u is outside the supported 3.%d..3.%d", dll, version >> 8, version & 0xff,
                 HYDROARM_PY_MINOR_MIN, HYDROARM_PY_MINOR_MAX);
        FreeLibrary(h);
        return -1;
    }
    if (strstr(version_text, "free-threading") != NULL) {
        snprintf(err, errsize, "%s: free-threaded build (not supported: untested with our native FMI layer)", dll);
        FreeLibrary(h);
        return -1;
    }
    dirname_of(dll, home, sizeof home);
    if (!has_stdlib(home)) {
        snprintf(err, errsize, "%s: no standard library under %s (Lib\\os.py, Lib\\encodings)", dll, home);
        FreeLibrary(h);
        return -1;
    }
    if (initialise(h, home, err, errsize) != 0) return -1; /* stays loaded: it may be half set up */
    g_handle = h;
    g_version = version;
    snprintf(g_origin, sizeof g_origin, "CPython %.*s from %s (home %s)", (int)strcspn(version_text, " "), version_text,
             dll, home);
    return 0;
}

/* A directory of a Python installation: its python3X.dll, newest X first. */
static int try_directory(const char* dir, char* err, size_t errsize)
{
    int minor;
    char dll[RT_PATH_MAX];
    for (minor = HYDROARM_PY_MINOR_MAX; minor >= HYDROARM_PY_MINOR_MIN; --minor) {
        snprintf(dll, sizeof dll, "%s\\python3%d.dll", dir, minor);
        if (is_file(dll)) return try_dll(dll, err, errsize);
    }
    snprintf(err, errsize, "no python3%d.dll ... python3%d.dll in %s", HYDROARM_PY_MINOR_MAX, HYDROARM_PY_MINOR_MIN, dir);
    return -1;
}

/* %HYDROARM_PYTHON%: python.exe (path or name on PATH), python3X.dll, or python3.dll. */
static int try_named(const char* value, char* err, size_t errsize)
{
    char path[RT_PATH_MAX];
    char dir[RT_PATH_MAX];
    char* file_part = NULL;
    if (ends_with_dll(value)) {
        if (!is_file(value)) {
            snprintf(err, errsize, "no such file");
            return -1;
        }
        if (_stricmp(base_name(value), "python3.dll") == 0) { /* the stable-ABI forwarder: its full DLL */
            dirname_of(value, dir, sizeof dir);
            return try_directory(dir, err, errsize);
        }
        return try_dll(value, err, errsize);
    }
    if (strchr(value, '\\') == NULL && strchr(value, '/') == NULL) {
        DWORD n = SearchPathA(NULL, value, ".exe", sizeof path, path, &file_part);
        if (n == 0 || n >= sizeof path) {
            snprintf(err, errsize, "not found on PATH");
            return -1;
        }
    } else if (!is_file(value)) {
        snprintf(err, errsize, "no such file");
        return -1;
    } else {
        snprintf(path, sizeof path, "%s", value);
    }
    dirname_of(path, dir, sizeof dir);
    return try_directory(dir, err, errsize);
}

/* PEP 514: Software\Python\PythonCore\3.X\InstallPath (default value), newest X first. */
static int try_registry(Trail* trail)
{
    static const struct {
        HKEY root;
        const char* name;
    } roots[] = {{HKEY_CURRENT_USER, "HKEY_CURRENT_USER"}, {HKEY_LOCAL_MACHINE, "HKEY_LOCAL_MACHINE"}};
    size_t r;
    int minor, found = 0;
    char err[1024];
    for (r = 0; r < sizeof roots / sizeof roots[0]; ++r) {
        for (minor = HYDROARM_PY_MINOR_MAX; minor >= HYDROARM_PY_MINOR_MIN; --minor) {
            char key[128];
            char dir[RT_PATH_MAX];
            DWORD size = sizeof dir;
            size_t n;
            snprintf(key, sizeof key, "Software\\Python\\PythonCore\\3.%d\\InstallPath", minor);
            if (RegGetValueA(roots[r].root, key, NULL, RRF_RT_REG_SZ | RRF_SUBKEY_WOW6464KEY, NULL, dir, &size) !=
                ERROR_SUCCESS)
                continue;
            found = 1;
            n = strlen(dir);
            while (n > 0 && (dir[n - 1] == '\\' || dir[n - 1] == '/')) dir[--n] = '\0';
            if (try_directory(dir, err, sizeof err) == 0) return 0;
            trail_add(trail, "registry %s\\%s (%s): %s", roots[r].name, key, dir, err);
        }
    }
    if (!found)
        trail_add(trail, "registry (PEP 514): no Software\\Python\\PythonCore\\3.%d..3.%d\\InstallPath in "
                         "HKEY_CURRENT_USER or HKEY_LOCAL_MACHINE",
                  HYDROARM_PY_MINOR_MIN, HYDROARM_PY_MINOR_MAX);
    return -1;
}

/* A python3X.dll already in the process (a Python host). */
static int try_host_python(Trail* trail, int* present)
{
    int minor;
    char err[1024];
    *present = 0;
    for (minor = HYDROARM_PY_MINOR_MAX; minor >= HYDROARM_PY_MINOR_MIN; --minor) {
        char name[32], path[RT_PATH_MAX], home[RT_PATH_MAX];
        HMODULE h;
        fp_IsInitialized isInitialized;
        snprintf(name, sizeof name, "python3%d.dll", minor);
        h = GetModuleHandleA(name);
        if (h == NULL) continue;
        *present = 1;
        isInitialized = (fp_IsInitialized)(void*)sym(h, "Py_IsInitialized");
        if (isInitialized != NULL && isInitialized()) {
            g_handle = h;
            g_version = 0x0300u | (unsigned)minor;
            g_owned = 0;
            snprintf(g_origin, sizeof g_origin, "the Python 3.%d already running in this process", minor);
            return 0;
        }
        if (GetModuleFileNameA(h, path, sizeof path) == 0) snprintf(path, sizeof path, "%s", name);
        dirname_of(path, home, sizeof home);
        if (!has_stdlib(home)) {
            trail_add(trail, "%s already loaded in the process: no standard library under %s", path, home);
            return -1;
        }
        if (initialise(h, home, err, sizeof err) != 0) {
            trail_add(trail, "%s already loaded in the process: %s", path, err);
            return -1;
        }
        g_handle = h;
        g_version = 0x0300u | (unsigned)minor;
        snprintf(g_origin, sizeof g_origin, "CPython 3.%d already loaded in the process from %s (home %s)", minor, path,
                 home);
        return 0;
    }
    return -1;
}

int hydroarm_python_ensure(char* message, size_t message_size)
{
    static Trail trail;
    char err[2048];
    char env[RT_PATH_MAX];
    char path[RT_PATH_MAX];
    char dir[RT_PATH_MAX];
    char* file_part = NULL;
    DWORD n;
    int present;

    if (g_ready) {
        copy_out(message, message_size, g_origin);
        return 0;
    }
    memset(&trail, 0, sizeof trail);

    if (try_host_python(&trail, &present) == 0) return succeed("the process", message, message_size);
    if (present) goto fail; /* a second CPython in the same process would clash */

    n = GetEnvironmentVariableA("HYDROARM_PYTHON", env, sizeof env);
    if (n > 0 && n < sizeof env) {
        if (try_named(env, err, sizeof err) == 0) return succeed("HYDROARM_PYTHON", message, message_size);
        trail_add(&trail, "HYDROARM_PYTHON=%s: %s (when HYDROARM_PYTHON is set nothing else is tried)", env, err);
        goto fail;
    }
    trail_add(&trail, "HYDROARM_PYTHON: not set");

    if (try_registry(&trail) == 0) return succeed("the registry (PEP 514)", message, message_size);

    n = SearchPathA(NULL, "python.exe", NULL, sizeof path, path, &file_part);
    if (n > 0 && n < sizeof path) {
        dirname_of(path, dir, sizeof dir);
        if (try_directory(dir, err, sizeof err) == 0) return succeed("python.exe on PATH", message, message_size);
        trail_add(&trail, "python.exe on PATH (%s): %s", path, err);
    } else {
        trail_add(&trail, "python.exe on PATH: not found");
    }

fail:
    {
        char text[TRAIL_MAX + 256];
        snprintf(text, sizeof text,
                 "no usable CPython 3.%d..3.%d found; tried: %s. Install one (python.org's installer registers it), "
                 "or set HYDROARM_PYTHON to a python.exe or python3X.dll (docs/interop.md)",
                 HYDROARM_PY_MINOR_MIN, HYDROARM_PY_MINOR_MAX, trail.text);
        if (verbose()) fprintf(stderr, "hydroarm python runtime: %s\n", text);
        copy_out(message, message_size, text);
    }
    return -1;
}

void* hydroarm_python_symbol(const char* name)
{
    if (!g_ready || name == NULL) return NULL;
    return (void*)sym(g_handle, name);
}

unsigned hydroarm_python_version(void) { return g_ready ? g_version : 0; }

int hydroarm_python_owned(void) { return g_ready ? g_owned : 0; }
