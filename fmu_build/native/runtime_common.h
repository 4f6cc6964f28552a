/*
 * runtime_common.h -- the part of python_runtime.h's implementation that does not depend on the
 * operating system: the declared version range, the state of the one CPython a layer loads, the
 * trail of the candidates tried (for the error message), and the success path.
 *
 * Included by exactly one of python_runtime.c (POSIX) and python_runtime_win32.c (Windows), after
 * RT_PATH_MAX is defined; everything here is static to that translation unit. The handle of the
 * loaded runtime (void* / HMODULE) stays in each file.
 */
#ifndef HYDROARM_RUNTIME_COMMON_H
#define HYDROARM_RUNTIME_COMMON_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The declared range: every version in it runs the FMUs (tests/test_foreign_machine.py). */
#define HYDROARM_PY_MINOR_MIN 10
#define HYDROARM_PY_MINOR_MAX 13

#define TRAIL_MAX 6144

static int g_ready = 0;                 /* a runtime is loaded and initialised */
static unsigned g_version = 0;          /* 0xMMmm */
static int g_owned = 0;                 /* this library called Py_InitializeEx */
static char g_origin[RT_PATH_MAX + 256]; /* what was chosen, for the verbose line */

/* ------------------------------------------------------------------------- */
/* The trail of candidates tried, for the error message                       */
/* ------------------------------------------------------------------------- */
typedef struct {
    char text[TRAIL_MAX];
    size_t len;
} Trail;

static void trail_add(Trail* t, const char* fmt, ...)
{
    va_list ap;
    int n;
    if (t->len + 8 >= sizeof t->text) return;
    if (t->len > 0) {
        memcpy(t->text + t->len, "; ", 2);
        t->len += 2;
    }
    va_start(ap, fmt);
    n = vsnprintf(t->text + t->len, sizeof t->text - t->len, fmt, ap);
    va_end(ap);
    if (n < 0) n = 0;
    t->len += (size_t)n;
    if (t->len >= sizeof t->text) t->len = sizeof t->text - 1;
    t->text[t->len] = '\0';
}

static void copy_out(char* out, size_t size, const char* text)
{
    if (out == NULL || size == 0) return;
    snprintf(out, size, "%s", text);
}

static int verbose(void)
{
    const char* v = getenv("HYDROARM_PYTHON_VERBOSE");
    return v != NULL && v[0] != '\0' && strcmp(v, "0") != 0;
}

/* "3.12.1 (main, ...)" -> 0x030C; 0 if unparsable. */
static unsigned parse_version(const char* text)
{
    int major = 0, minor = 0;
    if (text == NULL || sscanf(text, "%d.%d", &major, &minor) != 2 || major < 0 || minor < 0) return 0;
    return ((unsigned)major << 8) | (unsigned)minor;
}

static int version_in_range(unsigned v)
{
    return (v >> 8) == 3 && (int)(v & 0xff) >= HYDROARM_PY_MINOR_MIN && (int)(v & 0xff) <= HYDROARM_PY_MINOR_MAX;
}

/* The runtime chosen (g_origin) is ready: say so if asked (HYDROARM_PYTHON_VERBOSE), and report it. */
static int succeed(const char* how, char* message, size_t message_size)
{
    g_ready = 1;
    if (verbose()) fprintf(stderr, "hydroarm python runtime: %s, via %s%s\n", g_origin, how,
                           g_owned ? ", initialised by this FMU" : "");
    copy_out(message, message_size, g_origin);
    return 0;
}

#endif
