/* Runs the arm's native kernel (hydroarm_kernel.so / .dll) on requests read from stdin, for the
 * tests on other machines (tests/test_native_kernel_platforms.py: aarch64 under qemu, Windows under
 * wine). A request is one line: a letter (d = hk_details at io[0..4] with inputs io[5], io[6];
 * p = hk_dopri5; k = hk_rk4), the lengths of P, cfg and io, then their doubles (hexadecimal
 * floats). The answer is one line: the status and io (or the details' outputs) after the call,
 * as %a. With a third argument "ucrt" (Windows), the kernel is handed ucrtbase's math first. */
#include <stdio.h>
#include <stdlib.h>
#ifdef _WIN32
#include <windows.h>
#define LOAD(path) ((void *)LoadLibraryA(path))
#define SYM(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#else
#include <dlfcn.h>
#define LOAD(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYM(lib, name) dlsym(lib, name)
#endif

typedef int (*details_fn)(const double *, const double *, double, double, double *);
typedef int (*step_fn)(const double *, const double *, double *);
typedef int (*set_math_fn)(void *, void *, void *, void *, void *);

static double buffer[3][256];

/* Each number a token read by strtod (which takes hexadecimal floats everywhere; a C runtime's
 * scanf %la does not always). */
static int read_doubles(double *out, int n)
{
    char token[64], *end;
    for (int i = 0; i < n; i++) {
        if (scanf("%63s", token) != 1)
            return 0;
        out[i] = strtod(token, &end);
        if (*end != '\0')
            return 0;
    }
    return 1;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: kernel_probe LIBRARY [ucrt]\n");
        return 2;
    }
    void *lib = LOAD(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 3;
    }
    details_fn details = (details_fn)SYM(lib, "hk_details");
    step_fn dopri5 = (step_fn)SYM(lib, "hk_dopri5"), rk4 = (step_fn)SYM(lib, "hk_rk4");
    set_math_fn set_math = (set_math_fn)SYM(lib, "hk_set_math");
    if (!details || !dopri5 || !rk4 || !set_math) {
        fprintf(stderr, "missing exports\n");
        return 4;
    }
    if (argc > 2) {
#ifdef _WIN32
        HMODULE ucrt = LoadLibraryA("ucrtbase.dll");
        void *f[5] = {0};
        const char *names[5] = {"cos", "sin", "tanh", "sqrt", "pow"};
        for (int i = 0; ucrt && i < 5; i++)
            f[i] = (void *)GetProcAddress(ucrt, names[i]);
        printf("set_math %d\n", set_math(f[0], f[1], f[2], f[3], f[4]));
#else
        printf("set_math %d\n", set_math(NULL, NULL, NULL, NULL, NULL));
#endif
    }
    char kind;
    int n[3];
    while (scanf(" %c %d %d %d", &kind, &n[0], &n[1], &n[2]) == 4) {
        if (n[0] > 256 || n[1] > 256 || n[2] > 200 || !read_doubles(buffer[0], n[0]) || !read_doubles(buffer[1], n[1])
            || !read_doubles(buffer[2], n[2]))
            return 5;
        double *io = buffer[2];
        int status, count = n[2];
        if (kind == 'd') {
            status = details(buffer[0], io, io[5], io[6], io + 7);
            count = 7 + 5 + (int)buffer[1][0];
        } else {
            status = (kind == 'p' ? dopri5 : rk4)(buffer[0], buffer[1], io);
        }
        printf("%d", status);
        for (int i = 0; i < count; i++)
            printf(" %a", io[i]);
        printf("\n");
        fflush(stdout);
    }
    printf("done\n");
    return 0;
}
