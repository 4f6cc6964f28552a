/*
 * python_runtime.c -- find, load and initialise a CPython runtime at run time (python_runtime.h).
 *
 * Why: the FMU's Python code needs only the standard library and what is packed in its resources,
 * so any CPython 3.10 .. 3.13 can run it.  Hard-coding the interpreter that built the FMU made the
 * FMUs unusable on every other machine.
 *
 * Order (the first usable one wins; docs/interop.md):
 *   0. the process already has Python (a Python host such as fmpy, or a C host linking libpython):
 *      that one, initialised here if the host has not done it;
 *   1. $HYDROARM_PYTHON: an interpreter or a libpython (file path, or a name searched like
 *      dlopen/PATH do).  When set, it is the only candidate: an explicit choice is never replaced
 *      silently by another Python;
 *   2. the interpreter that built the FMU (compile-time defines below), if its libpython and
 *      standard library are still there;
 *   3. the python3 on PATH (asked for its libpython with `python3 -I -S -c ...`);
 *   4. the sonames libpython3.13.so.1.0 ... libpython3.10.so.1.0 (the dynamic linker's search path).
 *
 * Each loaded runtime is initialised with its own prefix: Py_SetPythonHome(that installation's
 * base prefix) (PYTHONHOME for the duration of Py_InitializeEx where Py_SetPythonHome is gone),
 * and the program name is that installation's interpreter, never a virtual environment's (a
 * venv's site-packages belong to another interpreter, and the FMU does not need them).  A candidate is only initialised after its
 * standard library was found on disk, because Py_InitializeEx aborts the process when it cannot
 * import the encodings module.  The PyConfig API is not used: its struct layout differs between
 * minor versions and we compile without Python headers.
 *
 * Compile-time defines (all optional, set by fmu_build/native_shim.py):
 *   HYDROARM_BUILD_PYTHON      sys.executable of the building interpreter (for messages)
 *   HYDROARM_BUILD_LIBPYTHON   its shared libpython (absolute path)
 *   HYDROARM_BUILD_HOME        its sys.base_prefix
 *   HYDROARM_BUILD_PROGRAM     its base interpreter (sys._base_executable, not a venv's python)
 *   HYDROARM_BUILD_VERSION     its "major.minor"
 *
 * Environment: HYDROARM_PYTHON (above); HYDROARM_PYTHON_VERBOSE=1 prints the chosen runtime (or the
 * failure) on stderr, to answer "which Python runs my FMU?".
 *
 * Only the C library and libdl; C99.
 */
#define _GNU_SOURCE
#include "python_runtime.h"

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <wchar.h>

/* Messages and paths are built with snprintf into fixed buffers; cutting an over-long one is the
   intended behaviour, not a defect GCC needs to point out. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wformat-truncation"
#endif

#ifndef HYDROARM_BUILD_PYTHON
#define HYDROARM_BUILD_PYTHON ""
#endif
#ifndef HYDROARM_BUILD_LIBPYTHON
#define HYDROARM_BUILD_LIBPYTHON ""
#endif
#ifndef HYDROARM_BUILD_HOME
#define HYDROARM_BUILD_HOME ""
#endif
#ifndef HYDROARM_BUILD_PROGRAM
#define HYDROARM_BUILD_PROGRAM ""
#endif
#ifndef HYDROARM_BUILD_VERSION
#define HYDROARM_BUILD_VERSION ""
#endif

/* How long `python3 -c ...` may take to describe itself before it is killed. */
#define PROBE_TIMEOUT_MS 10000

#define RT_PATH_MAX 4096
#include "runtime_common.h"

extern char** environ;

static void* g_handle = NULL;           /* dlopen handle, or RTLD_DEFAULT for the host's Python */

/* ------------------------------------------------------------------------- */
/* Small file-system helpers                                                  */
/* ------------------------------------------------------------------------- */
static int is_file(const char* path)
{
    struct stat st;
    return path[0] != '\0' && stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

static int is_executable_file(const char* path) { return is_file(path) && access(path, X_OK) == 0; }

static void dirname_of(const char* path, char* out, size_t size)
{
    const char* slash = strrchr(path, '/');
    if (slash == NULL) {
        snprintf(out, size, ".");
    } else if (slash == path) {
        snprintf(out, size, "/");
    } else {
        snprintf(out, size, "%.*s", (int)(slash - path), path);
    }
}

/* Find an executable named `name` on $PATH; 0 and the path in out if found. */
static int search_path(const char* name, char* out, size_t size)
{
    const char* path = getenv("PATH");
    const char* p;
    if (path == NULL || path[0] == '\0') return -1;
    p = path;
    while (*p != '\0') {
        const char* end = strchr(p, ':');
        size_t n = end != NULL ? (size_t)(end - p) : strlen(p);
        if (n == 0) {
            snprintf(out, size, "./%s", name);
        } else {
            snprintf(out, size, "%.*s/%s", (int)n, p, name);
        }
        if (is_executable_file(out)) return 0;
        if (end == NULL) break;
        p = end + 1;
    }
    return -1;
}

/* The standard library of CPython major.minor under home (lib/ or Fedora's lib64/)? */
static int has_stdlib(const char* home, int minor)
{
    static const char* const libdirs[] = {"lib", "lib64"};
    char path[RT_PATH_MAX];
    size_t i;
    for (i = 0; i < sizeof libdirs / sizeof libdirs[0]; ++i) {
        snprintf(path, sizeof path, "%s/%s/python3.%d/os.py", home, libdirs[i], minor);
        if (!is_file(path)) continue;
        snprintf(path, sizeof path, "%s/%s/python3.%d/encodings/__init__.py", home, libdirs[i], minor);
        if (is_file(path)) return 1;
    }
    return 0;
}

/* Derive the installation prefix from where libpython lives: <prefix>/lib/libpython3.X.so
 * (pyenv, python.org builds, conda) or <prefix>/lib/<multiarch>/libpython3.X.so (Debian). */
static int home_from_library(const char* libpath, int minor, char* out, size_t size)
{
    char dir[RT_PATH_MAX];
    char real[PATH_MAX];
    int up;
    /* through symlinks first: with a merged /usr, /lib/<multiarch>/ would give the prefix "/" */
    if (realpath(libpath, real) != NULL) libpath = real;
    dirname_of(libpath, dir, sizeof dir);
    for (up = 0; up < 3; ++up) {
        char parent[RT_PATH_MAX];
        dirname_of(dir, parent, sizeof parent);
        if (strcmp(parent, dir) == 0) break;
        if (has_stdlib(parent, minor)) {
            snprintf(out, size, "%s", parent);
            return 0;
        }
        snprintf(dir, sizeof dir, "%s", parent);
    }
    return -1;
}

/* ------------------------------------------------------------------------- */
/* Asking an interpreter where its libpython and prefix are                   */
/* ------------------------------------------------------------------------- */
typedef struct {
    char implementation[64];
    char version[32];
    char base_prefix[RT_PATH_MAX];
    char base_executable[RT_PATH_MAX];
    char libdir[RT_PATH_MAX];
    char instsoname[256];
    char ldlibrary[256];
    char multiarch[128];
    char gil_disabled[16];
} ProbeResult;

/* -I: no user site, no PYTHON* variables, so the answer is the installation's own;
 * -S: no site import (faster; sysconfig does not need it). */
static const char PROBE_CODE[] =
    "import sys, sysconfig\n"
    "v = sysconfig.get_config_var\n"
    "print('hydroarm-probe')\n"
    "print(sys.implementation.name)\n"
    "print('%d.%d' % sys.version_info[:2])\n"
    "print(sys.base_prefix)\n"
    "print(getattr(sys, '_base_executable', '') or sys.executable or '')\n"
    "for k in ('LIBDIR', 'INSTSONAME', 'LDLIBRARY', 'MULTIARCH', 'Py_GIL_DISABLED'):\n"
    "    print(v(k) or '')\n";

static long elapsed_ms(const struct timespec* start)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (long)(now.tv_sec - start->tv_sec) * 1000 + (now.tv_nsec - start->tv_nsec) / 1000000;
}

/* Run `python -I -S -c PROBE_CODE`; 0 and the parsed answer, or -1 and why in err. */
static int probe_interpreter(const char* python, ProbeResult* r, char* err, size_t errsize)
{
    int fds[2];
    pid_t pid;
    posix_spawn_file_actions_t actions;
    char* argv[6];
    char out[4 * RT_PATH_MAX];
    size_t len = 0;
    int status = 0, rc, timed_out = 0;
    struct timespec start;
    char* lines[16];
    int nlines = 0;
    char* p;

    if (pipe2(fds, O_CLOEXEC) != 0) {
        snprintf(err, errsize, "pipe failed: %s", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    argv[0] = (char*)python;
    argv[1] = (char*)"-I";
    argv[2] = (char*)"-S";
    argv[3] = (char*)"-c";
    argv[4] = (char*)PROBE_CODE;
    argv[5] = NULL;
    rc = posix_spawn(&pid, python, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        snprintf(err, errsize, "cannot run it: %s", strerror(rc));
        return -1;
    }
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (;;) {
        struct pollfd pfd;
        long left = PROBE_TIMEOUT_MS - elapsed_ms(&start);
        ssize_t n;
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        pfd.fd = fds[0];
        pfd.events = POLLIN;
        pfd.revents = 0;
        rc = poll(&pfd, 1, (int)left);
        if (rc < 0 && errno == EINTR) continue;
        if (rc <= 0) {
            timed_out = rc == 0;
            break;
        }
        if (len + 1 >= sizeof out) { /* more than any answer of ours: drain and ignore */
            char sink[512];
            n = read(fds[0], sink, sizeof sink);
        } else {
            n = read(fds[0], out + len, sizeof out - 1 - len);
            if (n > 0) len += (size_t)n;
        }
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
    }
    close(fds[0]);
    out[len] = '\0';
    if (timed_out) kill(pid, SIGKILL);
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (timed_out) {
        snprintf(err, errsize, "did not answer within %d s", PROBE_TIMEOUT_MS / 1000);
        return -1;
    }
    /* split into lines, from our marker on: a python3 may print warnings to stderr first */
    p = strstr(out, "hydroarm-probe\n");
    if (p == NULL) p = out;
    while (nlines < (int)(sizeof lines / sizeof lines[0]) && *p != '\0') {
        char* nl = strchr(p, '\n');
        lines[nlines++] = p;
        if (nl == NULL) break;
        *nl = '\0';
        p = nl + 1;
    }
    if (nlines < 10 || strcmp(lines[0], "hydroarm-probe") != 0) {
        const char* last = nlines > 0 ? lines[nlines - 1] : "";
        int i;
        for (i = nlines - 1; i >= 0 && last[0] == '\0'; --i) last = lines[i];
        if (WIFEXITED(status) && WEXITSTATUS(status) != 0) {
            snprintf(err, errsize, "it exited with status %d: %.300s", WEXITSTATUS(status), last);
        } else {
            snprintf(err, errsize, "unexpected answer: %.300s", last);
        }
        return -1;
    }
    snprintf(r->implementation, sizeof r->implementation, "%s", lines[1]);
    snprintf(r->version, sizeof r->version, "%s", lines[2]);
    snprintf(r->base_prefix, sizeof r->base_prefix, "%s", lines[3]);
    snprintf(r->base_executable, sizeof r->base_executable, "%s", lines[4]);
    snprintf(r->libdir, sizeof r->libdir, "%s", lines[5]);
    snprintf(r->instsoname, sizeof r->instsoname, "%s", lines[6]);
    snprintf(r->ldlibrary, sizeof r->ldlibrary, "%s", lines[7]);
    snprintf(r->multiarch, sizeof r->multiarch, "%s", lines[8]);
    snprintf(r->gil_disabled, sizeof r->gil_disabled, "%s", lines[9]);
    return 0;
}

/* ------------------------------------------------------------------------- */
/* Loading and initialising one libpython                                     */
/* ------------------------------------------------------------------------- */
typedef int (*fp_IsInitialized)(void);
typedef void (*fp_InitializeEx)(int);
typedef const char* (*fp_GetVersion)(void);
typedef void* (*fp_SaveThread)(void);
typedef void (*fp_SetProgramName)(const wchar_t*);
typedef wchar_t* (*fp_DecodeLocale)(const char*, size_t*);

static void* sym(void* handle, const char* name) { return dlsym(handle, name); }

/* Initialise the runtime behind handle with home as its prefix; 0 or -1 (err). */
static int initialise(void* handle, const char* home, const char* program, char* err, size_t errsize)
{
    fp_IsInitialized isInitialized;
    fp_InitializeEx initializeEx;
    fp_SaveThread saveThread;
    fp_SetProgramName setProgramName;
    fp_SetProgramName setPythonHome; /* same signature */
    fp_DecodeLocale decodeLocale;
    char* saved_home = NULL;
    const char* old_home;
    wchar_t* whome;

    *(void**)(&isInitialized) = sym(handle, "Py_IsInitialized");
    *(void**)(&initializeEx) = sym(handle, "Py_InitializeEx");
    *(void**)(&saveThread) = sym(handle, "PyEval_SaveThread");
    *(void**)(&setProgramName) = sym(handle, "Py_SetProgramName");
    *(void**)(&setPythonHome) = sym(handle, "Py_SetPythonHome");
    *(void**)(&decodeLocale) = sym(handle, "Py_DecodeLocale");
    if (isInitialized == NULL || initializeEx == NULL || saveThread == NULL || sym(handle, "PyGILState_Ensure") == NULL) {
        snprintf(err, errsize, "not a CPython runtime (Py_InitializeEx/PyEval_SaveThread/PyGILState_Ensure missing)");
        return -1;
    }
    if (isInitialized()) return 0; /* someone else did it: not ours */
    /* The program name only sets sys.executable (home fixes the prefix); it stays referenced by
       the interpreter for its whole life, so it is never freed. */
    if (program != NULL && program[0] != '\0' && setProgramName != NULL && decodeLocale != NULL) {
        wchar_t* wprogram = decodeLocale(program, NULL);
        if (wprogram != NULL) setProgramName(wprogram);
    }
    /* Py_SetPythonHome (3.10 .. 3.13) leaves the environment, hence the FMU's os.environ and its
       child processes, untouched; a PYTHONHOME of the host's would override it, so it is hidden
       for the duration of the initialisation. Without Py_SetPythonHome, PYTHONHOME itself. */
    old_home = getenv("PYTHONHOME");
    if (old_home != NULL) saved_home = strdup(old_home);
    whome = (setPythonHome != NULL && decodeLocale != NULL) ? decodeLocale(home, NULL) : NULL;
    if (whome != NULL) {
        setPythonHome(whome); /* referenced for the interpreter's life: never freed */
        unsetenv("PYTHONHOME");
    } else {
        setenv("PYTHONHOME", home, 1);
    }
    initializeEx(0); /* 0: leave the host's signal handlers alone */
    if (saved_home != NULL) {
        setenv("PYTHONHOME", saved_home, 1);
        free(saved_home);
    } else {
        unsetenv("PYTHONHOME");
    }
    if (!isInitialized()) {
        snprintf(err, errsize, "Py_InitializeEx did not initialise it (home %s)", home);
        return -1;
    }
    /* The header's contract: the caller does not hold the GIL afterwards. The main thread
       state is kept by the interpreter; we never finalise (other FMUs may still use it). */
    (void)saveThread();
    g_owned = 1;
    return 0;
}

/* dlopen lib, check it, initialise it with home (derived from the library if empty).
 * expected: version the caller knows it must be (0 if unknown).  0 or -1 (reason in err). */
static int try_library(const char* lib, const char* home_hint, const char* program, unsigned expected,
                       char* err, size_t errsize)
{
    void* handle;
    fp_GetVersion getVersion;
    const char* version_text;
    unsigned version;
    Dl_info info;
    char libpath[RT_PATH_MAX];
    char home[RT_PATH_MAX];
    char program_buf[RT_PATH_MAX];

    /* RTLD_LOCAL first: a rejected candidate must not leave its symbols in the global scope. */
    handle = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (handle == NULL) {
        const char* e = dlerror();
        snprintf(err, errsize, "%s", e != NULL ? e : "dlopen failed");
        return -1;
    }
    *(void**)(&getVersion) = sym(handle, "Py_GetVersion");
    if (getVersion == NULL) {
        snprintf(err, errsize, "not a libpython (no Py_GetVersion)");
        dlclose(handle);
        return -1;
    }
    version_text = getVersion();
    version = parse_version(version_text);
    if (!version_in_range(version)) {
        snprintf(err, errsize, "Python %u.%u is outside the supported %d.%d..%d.%d", version >> 8, version & 0xff,
                 3, HYDROARM_PY_MINOR_MIN, 3, HYDROARM_PY_MINOR_MAX);
        dlclose(handle);
        return -1;
    }
    if (expected != 0 && version != expected) {
        snprintf(err, errsize, "it is Python %u.%u, expected %u.%u", version >> 8, version & 0xff, expected >> 8,
                 expected & 0xff);
        dlclose(handle);
        return -1;
    }
    if (strstr(version_text, "free-threading") != NULL) {
        snprintf(err, errsize, "free-threaded build (not supported: untested with our native FMI layer)");
        dlclose(handle);
        return -1;
    }
    memset(&info, 0, sizeof info);
    if (dladdr(*(void**)(&getVersion), &info) != 0 && info.dli_fname != NULL) {
        snprintf(libpath, sizeof libpath, "%s", info.dli_fname);
    } else {
        snprintf(libpath, sizeof libpath, "%s", lib);
    }
    if (home_hint != NULL && home_hint[0] != '\0') {
        snprintf(home, sizeof home, "%s", home_hint);
        if (!has_stdlib(home, (int)(version & 0xff))) {
            snprintf(err, errsize, "no standard library under %s (lib/python3.%u/os.py, encodings)", home,
                     version & 0xff);
            dlclose(handle);
            return -1;
        }
    } else if (home_from_library(libpath, (int)(version & 0xff), home, sizeof home) != 0) {
        snprintf(err, errsize, "no standard library python3.%u/os.py found above %s", version & 0xff, libpath);
        dlclose(handle);
        return -1;
    }
    if (sym(handle, "Py_IsInitialized") == NULL || sym(handle, "Py_InitializeEx") == NULL ||
        sym(handle, "PyEval_SaveThread") == NULL || sym(handle, "PyGILState_Ensure") == NULL) {
        snprintf(err, errsize, "not a CPython runtime (Py_InitializeEx/PyEval_SaveThread/PyGILState_Ensure missing)");
        dlclose(handle);
        return -1;
    }
    if (program == NULL || program[0] == '\0') {
        snprintf(program_buf, sizeof program_buf, "%s/bin/python3.%u", home, version & 0xff);
        program = is_executable_file(program_buf) ? program_buf : "";
    }
    /* Accepted: make its symbols global, for pythonfmu's library and CPython's extension modules. */
    if (dlopen(libpath, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD) == NULL && dlopen(lib, RTLD_NOW | RTLD_GLOBAL) == NULL) {
        const char* e = dlerror();
        snprintf(err, errsize, "cannot make it global: %s", e != NULL ? e : "dlopen failed");
        dlclose(handle);
        return -1;
    }
    if (initialise(handle, home, program, err, errsize) != 0) return -1; /* stays loaded: it is global now */
    g_handle = handle;
    g_version = version;
    snprintf(g_origin, sizeof g_origin, "CPython %.*s from %s (home %s)", (int)strcspn(version_text, " "), version_text,
             libpath, home);
    return 0;
}

/* Ask the interpreter for its libpython and prefix, then load that. */
static int try_interpreter(const char* python, char* err, size_t errsize)
{
    ProbeResult r;
    char perr[512];
    unsigned version;
    char candidates[5][RT_PATH_MAX];
    int ncand = 0, i, minor;
    char tried[2048] = "";
    size_t tlen = 0;

    memset(&r, 0, sizeof r);
    if (probe_interpreter(python, &r, perr, sizeof perr) != 0) {
        snprintf(err, errsize, "%s", perr);
        return -1;
    }
    if (strcmp(r.implementation, "cpython") != 0) {
        snprintf(err, errsize, "not CPython (%s)", r.implementation);
        return -1;
    }
    version = parse_version(r.version);
    if (!version_in_range(version)) {
        snprintf(err, errsize, "Python %s is outside the supported 3.%d..3.%d", r.version, HYDROARM_PY_MINOR_MIN,
                 HYDROARM_PY_MINOR_MAX);
        return -1;
    }
    if (strcmp(r.gil_disabled, "1") == 0) {
        snprintf(err, errsize, "free-threaded build (not supported: untested with our native FMI layer)");
        return -1;
    }
    minor = (int)(version & 0xff);
    /* INSTSONAME is the file the dynamic linker loads; Debian keeps it under LIBDIR/MULTIARCH and
       reports Py_ENABLE_SHARED=0 (its python3 is static) although libpython3.X.so.1.0 is there. */
#define ADD_CANDIDATE(...)                                                               \
    do {                                                                                 \
        int dup_;                                                                        \
        snprintf(candidates[ncand], sizeof candidates[ncand], __VA_ARGS__);              \
        for (dup_ = 0; dup_ < ncand && strcmp(candidates[dup_], candidates[ncand]); ++dup_) \
            ;                                                                            \
        if (dup_ == ncand) ++ncand;                                                      \
    } while (0)
    if (strstr(r.instsoname, ".so") != NULL) ADD_CANDIDATE("%s/%s", r.libdir, r.instsoname);
    if (strstr(r.instsoname, ".so") != NULL && r.multiarch[0] != '\0')
        ADD_CANDIDATE("%s/%s/%s", r.libdir, r.multiarch, r.instsoname); /* LIBDIR=/usr/lib (older Debian) */
    if (strstr(r.ldlibrary, ".so") != NULL) ADD_CANDIDATE("%s/%s", r.libdir, r.ldlibrary);
    ADD_CANDIDATE("%s/libpython3.%d.so.1.0", r.libdir, minor);
    if (r.multiarch[0] != '\0') ADD_CANDIDATE("%s/%s/libpython3.%d.so.1.0", r.libdir, r.multiarch, minor);
#undef ADD_CANDIDATE
    for (i = 0; i < ncand; ++i) {
        if (is_file(candidates[i])) {
            return try_library(candidates[i], r.base_prefix, r.base_executable, version, err, errsize);
        }
        tlen += (size_t)snprintf(tried + tlen, tlen < sizeof tried ? sizeof tried - tlen : 0, "%s%s",
                                 i > 0 ? ", " : "", candidates[i]);
        if (tlen >= sizeof tried) tlen = sizeof tried - 1;
    }
    snprintf(err, errsize, "Python %s has no shared libpython (looked for %s)", r.version, tried);
    return -1;
}

/* A path or name naming a libpython rather than an interpreter? */
static int names_library(const char* s)
{
    const char* base = strrchr(s, '/');
    base = base != NULL ? base + 1 : s;
    return strncmp(base, "lib", 3) == 0 || strstr(base, ".so") != NULL;
}

/* $HYDROARM_PYTHON: an interpreter or a libpython, as a path or as a name. */
static int try_named(const char* value, char* err, size_t errsize)
{
    char path[RT_PATH_MAX];
    if (names_library(value)) return try_library(value, NULL, NULL, 0, err, errsize);
    if (strchr(value, '/') != NULL) {
        if (!is_executable_file(value)) {
            snprintf(err, errsize, "no such executable");
            return -1;
        }
        return try_interpreter(value, err, errsize);
    }
    if (search_path(value, path, sizeof path) != 0) {
        snprintf(err, errsize, "not found on PATH");
        return -1;
    }
    return try_interpreter(path, err, errsize);
}

/* The process already has libpython symbols (Python host, or a C host linking libpython). */
static int try_host_python(fp_IsInitialized isInitialized, Trail* trail)
{
    fp_GetVersion getVersion;
    unsigned version;
    char err[1024];
    *(void**)(&getVersion) = dlsym(RTLD_DEFAULT, "Py_GetVersion");
    version = getVersion != NULL ? parse_version(getVersion()) : 0;
    if (isInitialized()) {
        /* The host chose its Python; only a version too old for the packed code is refused. */
        if ((version >> 8) != 3 || (int)(version & 0xff) < HYDROARM_PY_MINOR_MIN) {
            trail_add(trail, "the Python already running in this process: %u.%u is older than 3.%d", version >> 8, version & 0xff,
                      HYDROARM_PY_MINOR_MIN);
            return -1;
        }
        g_handle = RTLD_DEFAULT;
        g_version = version;
        g_owned = 0;
        snprintf(g_origin, sizeof g_origin, "the Python %u.%u already running in this process", version >> 8,
                 version & 0xff);
        return 0;
    }
    /* Loaded but not initialised: a second libpython in the same process would clash, so this
       one is the only candidate. */
    {
        Dl_info info;
        char home[RT_PATH_MAX];
        const char* libpath = "(the process)";
        memset(&info, 0, sizeof info);
        if (getVersion != NULL && dladdr(*(void**)(&getVersion), &info) != 0 && info.dli_fname != NULL)
            libpath = info.dli_fname;
        if (!version_in_range(version)) {
            trail_add(trail, "libpython already loaded in the process (%s): Python %u.%u is outside 3.%d..3.%d",
                      libpath, version >> 8, version & 0xff, HYDROARM_PY_MINOR_MIN, HYDROARM_PY_MINOR_MAX);
            return -1;
        }
        if (home_from_library(libpath, (int)(version & 0xff), home, sizeof home) != 0) {
            trail_add(trail, "libpython already loaded in the process (%s): no standard library found above it",
                      libpath);
            return -1;
        }
        if (initialise(RTLD_DEFAULT, home, "", err, sizeof err) != 0) {
            trail_add(trail, "libpython already loaded in the process (%s): %s", libpath, err);
            return -1;
        }
        g_handle = RTLD_DEFAULT;
        g_version = version;
        snprintf(g_origin, sizeof g_origin, "CPython %u.%u already loaded in the process from %s (home %s)",
                 version >> 8, version & 0xff, libpath, home);
        return 0;
    }
}

/* ------------------------------------------------------------------------- */
/* python_runtime.h                                                           */
/* ------------------------------------------------------------------------- */
int hydroarm_python_ensure(char* message, size_t message_size)
{
    static Trail trail;
    char err[2048];
    char path[RT_PATH_MAX];
    fp_IsInitialized hostIsInitialized;
    const char* env;
    int minor;

    if (g_ready) {
        copy_out(message, message_size, g_origin);
        return 0;
    }
    memset(&trail, 0, sizeof trail);

    *(void**)(&hostIsInitialized) = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (hostIsInitialized != NULL) {
        if (try_host_python(hostIsInitialized, &trail) == 0) return succeed("the process", message, message_size);
        goto fail;
    }

    env = getenv("HYDROARM_PYTHON");
    if (env != NULL && env[0] != '\0') {
        if (try_named(env, err, sizeof err) == 0) return succeed("HYDROARM_PYTHON", message, message_size);
        trail_add(&trail, "HYDROARM_PYTHON=%s: %s (when HYDROARM_PYTHON is set nothing else is tried)", env, err);
        goto fail;
    }
    trail_add(&trail, "HYDROARM_PYTHON: not set");

    if (HYDROARM_BUILD_LIBPYTHON[0] != '\0') {
        unsigned build_version = parse_version(HYDROARM_BUILD_VERSION);
        if (!is_file(HYDROARM_BUILD_LIBPYTHON)) {
            trail_add(&trail, "the building interpreter %s: %s is gone", HYDROARM_BUILD_PYTHON, HYDROARM_BUILD_LIBPYTHON);
        } else if (try_library(HYDROARM_BUILD_LIBPYTHON, HYDROARM_BUILD_HOME, HYDROARM_BUILD_PROGRAM, build_version, err,
                               sizeof err) == 0) {
            return succeed("the building interpreter", message, message_size);
        } else {
            trail_add(&trail, "the building interpreter %s (%s): %s", HYDROARM_BUILD_PYTHON, HYDROARM_BUILD_LIBPYTHON, err);
        }
    } else {
        trail_add(&trail, "the building interpreter: not recorded (it had no shared libpython)");
    }

    if (search_path("python3", path, sizeof path) == 0) {
        if (try_interpreter(path, err, sizeof err) == 0) return succeed("python3 on PATH", message, message_size);
        trail_add(&trail, "python3 on PATH (%s): %s", path, err);
    } else {
        const char* p = getenv("PATH");
        trail_add(&trail, "python3 on PATH: not found (PATH=%s)", p != NULL ? p : "");
    }

    for (minor = HYDROARM_PY_MINOR_MAX; minor >= HYDROARM_PY_MINOR_MIN; --minor) {
        char soname[64];
        snprintf(soname, sizeof soname, "libpython3.%d.so.1.0", minor);
        if (try_library(soname, NULL, NULL, 0, err, sizeof err) == 0) return succeed(soname, message, message_size);
        trail_add(&trail, "%s", err);
    }

fail:
    {
        char text[TRAIL_MAX + 256];
        snprintf(text, sizeof text,
                 "no usable CPython 3.%d..3.%d found; tried: %s. Install one, or set HYDROARM_PYTHON to a CPython "
                 "interpreter or libpython (docs/interop.md)",
                 HYDROARM_PY_MINOR_MIN, HYDROARM_PY_MINOR_MAX, trail.text);
        if (verbose()) fprintf(stderr, "hydroarm python runtime: %s\n", text);
        copy_out(message, message_size, text);
    }
    return -1;
}

void* hydroarm_python_symbol(const char* name)
{
    if (!g_ready || name == NULL) return NULL;
    return dlsym(g_handle, name);
}

unsigned hydroarm_python_version(void) { return g_ready ? g_version : 0; }

int hydroarm_python_owned(void) { return g_ready ? g_owned : 0; }
