/*
 * python_runtime.h -- find, load and initialise a CPython runtime inside an FMU's native library.
 *
 * Shared by the native libraries of our FMUs (the forwarding shim, and our own FMI 2.0 layer).
 * A C/C++ host has no Python of its own; a Python host (fmpy) already has one, which is used as is.
 *
 * Search order when the process has no Python yet (docs/interop.md):
 *   1. $HYDROARM_PYTHON: an interpreter (python3.x executable) or a libpython shared library;
 *   2. the interpreter that built the FMU, if it is still there;
 *   3. the python3 found on PATH;
 *   4. the well-known libpython sonames, newest first.
 * Any CPython 3.10 .. 3.13 is accepted; it is initialised with its own prefix.
 */
#ifndef HYDROARM_PYTHON_RUNTIME_H
#define HYDROARM_PYTHON_RUNTIME_H

#include <stddef.h>

/* Make sure a usable CPython is loaded (RTLD_GLOBAL) and initialised in this process.
 * Returns 0 when it is; the calling thread then does NOT hold the GIL: wrap every use of the
 * C API in PyGILState_Ensure / PyGILState_Release (found with hydroarm_python_symbol).
 * Returns -1 otherwise and writes into message (always NUL-terminated) one line naming every
 * candidate tried and why each failed. Never aborts the process. Idempotent; not thread-safe. */
int hydroarm_python_ensure(char *message, size_t message_size);

/* Address of a C-API symbol of the loaded runtime, or NULL (also before a successful ensure). */
void *hydroarm_python_symbol(const char *name);

/* Version of the loaded runtime as 0xMMmm (0x030B for 3.11); 0 if none is loaded. */
unsigned hydroarm_python_version(void);

/* 1 if this library initialised the interpreter (the host had no Python), else 0. */
int hydroarm_python_owned(void);

#endif
