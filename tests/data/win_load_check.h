/*
 * win_load_check.h -- what both Windows test hosts (fmi2_win_check.c, fmi3_win_check.c) do first:
 * load the FMU's DLL, printing load=ok or load=failed error=<GetLastError> <system text>, then look
 * up each named function, printing missing=<name> for each one absent and exports=<found>/<named>.
 */
#ifndef HYDROARM_WIN_LOAD_CHECK_H
#define HYDROARM_WIN_LOAD_CHECK_H

#include <stdio.h>
#include <string.h>
#include <windows.h>

/* The loaded DLL, or NULL (reported) when it does not load. */
static HMODULE load_or_report(const char *path)
{
    HMODULE lib;
    setvbuf(stdout, NULL, _IONBF, 0);
    SetErrorMode(SEM_FAILCRITICALERRORS); /* a missing DLL is an error code, not a dialog */
    lib = LoadLibraryA(path);
    if (lib == NULL) {
        DWORD code = GetLastError();
        char text[512] = "";
        FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, text, sizeof text, NULL);
        text[strcspn(text, "\r\n")] = '\0';
        printf("load=failed error=%lu %s\n", (unsigned long)code, text);
        return NULL;
    }
    printf("load=ok\n");
    return lib;
}

static void report_exports(HMODULE lib, const char *const *names, int n)
{
    int i, found = 0;
    for (i = 0; i < n; ++i) {
        if (GetProcAddress(lib, names[i]) != NULL) {
            ++found;
        } else {
            printf("missing=%s\n", names[i]);
        }
    }
    printf("exports=%d/%d\n", found, n);
}

#endif
