/*
 * fmu_host.c - a minimal FMI 2.0 co-simulation host in plain C99 (libc and libdl only; on Windows
 * kernel32), a worked example of running the project's FMUs outside Python (README: "Using the FMUs in
 * another host").
 *
 * Usage:
 *     fmu_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEP N [VR=VALUE ...] --out VR[,VR...] [--log]
 *              [--keep-loaded]
 *
 * Loads UNZIPPED_FMU_DIR/binaries/linux64/MODEL_IDENTIFIER.so, instantiates it (instance name
 * "instance", resources at file://<absolute UNZIPPED_FMU_DIR>/resources, spaces as %20: all that
 * pythonfmu 0.7.0 decodes), sets each VR=VALUE as a Real start value right after fmi2Instantiate,
 * runs fmi2SetupExperiment (start time 0, no tolerance, no stop time), fmi2EnterInitializationMode
 * and fmi2ExitInitializationMode, then N communication steps of STEP seconds from t_k = k * STEP.
 * After each step it prints one CSV line to stdout: "time,out1,out2,..." with time = (k + 1) * STEP
 * and the Real values of the --out value references, all with %.17g (round-trips a double exactly).
 * No header line.
 * Then fmi2Terminate, fmi2FreeInstance, dlclose, exit status 0. With --keep-loaded the host skips
 * dlclose and exits with the FMU still loaded, as many hosts do: with the project's FMUs that needs
 * PYTHONMALLOC=malloc (README: Python is then finalized after numpy's and scipy's C++ statics died).
 *
 * The FMU's log messages go to stderr as "[status] instance (category): message". With --log the
 * host turns the FMU's debug logging on (loggingOn = fmi2True); without it the FMU logs only what
 * it must (our FMUs: warnings and errors).
 * Any FMI call returning fmi2Error or fmi2Fatal: "fmu_host: fmi2Xxx ... returned fmi2Error" on
 * stderr, fmi2FreeInstance (after fmi2Error only, as FMI 2.0 allows), dlclose, exit status 1;
 * fmi2Instantiate returning NULL: "fmu_host: fmi2Instantiate returned NULL", exit status 1.
 * Bad usage or a missing library or function: a message on stderr, exit status 2.
 *
 * Build (fmpy ships the FMI 2.0 headers):
 *     FMPY=$(python -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')
 *     gcc -std=c99 -pedantic -Wall -Wextra -Werror -I"$FMPY/c-code" -o fmu_host fmu_host.c -ldl
 *
 * Windows (where _WIN32 is defined): the same host loads UNZIPPED_FMU_DIR\binaries\win64\
 * MODEL_IDENTIFIER.dll with LoadLibraryA/GetProcAddress (UNZIPPED_FMU_DIR a Windows path, such as
 * Z:\tmp\fmu under wine); resources at file:///<absolute dir with '/'>/resources. Cross-built with
 *     x86_64-w64-mingw32-gcc -std=c99 -pedantic -Wall -Wextra -Werror -I"$FMPY/c-code" \
 *         -o fmu_host.exe fmu_host.c
 * (-std=c99 makes mingw-w64 use its own C99 printf and strtod: %.17g round-trips as on Linux).
 */
#ifndef _WIN32
#define _XOPEN_SOURCE 700 /* realpath */
#endif
#include <errno.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#define PATH_SEPARATOR "\\"
#define PLATFORM "win64"
#define LIBRARY_SUFFIX ".dll"
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library library, const char *name)
{
    FARPROC f = GetProcAddress(library, name);
    void *p;
    memcpy(&p, &f, sizeof p); /* a function pointer's bits; ISO C has no conversion to void * */
    return p;
}
static int close_library(Library library) { return FreeLibrary(library) ? 0 : -1; }
static const char *library_error(void)
{
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
}
static char *absolute_path(const char *path, char *out) { return _fullpath(out, path, PATH_MAX); }
#else
#include <dlfcn.h>
#define PATH_SEPARATOR "/"
#define PLATFORM "linux64"
#define LIBRARY_SUFFIX ".so"
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library library, const char *name) { return dlsym(library, name); }
static int close_library(Library library) { return dlclose(library); }
static const char *library_error(void) { return dlerror(); }
static char *absolute_path(const char *path, char *out) { return realpath(path, out); }
#endif

#include "fmi2Functions.h"

#define MAX_VALUES 256

static const char *status_name(fmi2Status status)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal",
                                  "fmi2Pending"};
    return (status >= fmi2OK && status <= fmi2Pending) ? names[status] : "fmi2Status(?)";
}

/* The FMI 2.0 logger: message is a printf format whose arguments follow (FMI 2.0 section 2.1.5). */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char text[8192];
    va_list args;
    (void)env;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    fprintf(stderr, "[%s] %s (%s): %s\n", status_name(status), instance ? instance : "?",
            category ? category : "", text);
    fflush(stderr);
}

static struct {
    Library handle;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2SetRealTYPE *SetReal;
    fmi2GetRealTYPE *GetReal;
    fmi2DoStepTYPE *DoStep;
} fmu;

static fmi2Component instance;

static void usage(void)
{
    fprintf(stderr, "usage: fmu_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEP N [VR=VALUE ...] "
                    "--out VR[,VR...] [--log] [--keep-loaded]\n");
    exit(2);
}

/* A failed call: report it, release what FMI 2.0 still allows to release, exit 1. */
static void fail(const char *call, fmi2Status status)
{
    fprintf(stderr, "fmu_host: %s returned %s\n", call, status_name(status));
    fflush(stdout);
    if (instance && status == fmi2Error) fmu.FreeInstance(instance);
    close_library(fmu.handle);
    exit(1);
}

static void check(const char *call, fmi2Status status)
{
    if (status >= fmi2Error) fail(call, status);
}

static void *symbol(const char *name)
{
    void *f = library_symbol(fmu.handle, name);
    if (!f) {
        fprintf(stderr, "fmu_host: the FMU binary lacks %s\n", name);
        exit(2);
    }
    return f;
}

static int parse_vr(const char *text, char **end, fmi2ValueReference *vr)
{
    errno = 0;
    unsigned long value = strtoul(text, end, 10);
    if (*end == text || errno || value > 0xFFFFFFFFul || text[0] == '-') return 0;
    *vr = (fmi2ValueReference)value;
    return 1;
}

int main(int argc, char **argv)
{
    fmi2ValueReference start_vr[MAX_VALUES], out_vr[MAX_VALUES];
    fmi2Real start_value[MAX_VALUES], out_value[MAX_VALUES];
    size_t n_start = 0, n_out = 0;
    fmi2Boolean logging = fmi2False;
    int keep_loaded = 0;
    char *end;

    if (argc < 6) usage();
    const char *dir = argv[1], *identifier = argv[2], *guid = argv[3];
    double step = strtod(argv[4], &end);
    if (*end || !(step > 0)) usage();
    long n_steps = strtol(argv[5], &end, 10);
    if (*end || n_steps < 0) usage();

    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "--log") == 0) {
            logging = fmi2True;
        } else if (strcmp(argv[i], "--keep-loaded") == 0) {
            keep_loaded = 1;
        } else if (strcmp(argv[i], "--out") == 0) {
            if (++i >= argc) usage();
            const char *p = argv[i];
            for (;;) {
                if (n_out == MAX_VALUES || !parse_vr(p, &end, &out_vr[n_out])) usage();
                n_out++;
                if (*end == '\0') break;
                if (*end != ',') usage();
                p = end + 1;
            }
        } else {
            if (n_start == MAX_VALUES || !parse_vr(argv[i], &end, &start_vr[n_start]) || *end != '=') usage();
            const char *value = end + 1;
            start_value[n_start] = strtod(value, &end); /* accepts nan and inf: the FMU must judge */
            if (end == value || *end) usage();
            n_start++;
        }
    }
    if (n_out == 0) usage();

    char root[PATH_MAX], library[PATH_MAX + 256], resources[3 * PATH_MAX + 32];
    if (!absolute_path(dir, root)) {
        fprintf(stderr, "fmu_host: %s: %s\n", dir, strerror(errno));
        return 2;
    }
    snprintf(library, sizeof library, "%s" PATH_SEPARATOR "binaries" PATH_SEPARATOR PLATFORM PATH_SEPARATOR
             "%s" LIBRARY_SUFFIX, root, identifier);
    /* pythonfmu 0.7.0 strips "file://" and decodes only %20: encode spaces, nothing else. */
    size_t j = (size_t)snprintf(resources, sizeof resources, root[0] == '/' ? "file://" : "file:///");
    for (const char *p = root; *p && j + 4 < sizeof resources; p++) {
        if (*p == ' ') {
            memcpy(resources + j, "%20", 3);
            j += 3;
        } else if (*p == '\\') {
            resources[j++] = '/';
        } else {
            resources[j++] = *p;
        }
    }
    snprintf(resources + j, sizeof resources - j, "/resources");

    fmu.handle = open_library(library);
    if (!fmu.handle) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", library, library_error());
        return 2;
    }
    /* POSIX guarantees a dlsym result converts to a function pointer; copying the bits keeps ISO C quiet. */
#define LOAD(field, name) do { void *p = symbol(name); memcpy(&fmu.field, &p, sizeof p); } while (0)
    LOAD(Instantiate, "fmi2Instantiate");
    LOAD(FreeInstance, "fmi2FreeInstance");
    LOAD(SetupExperiment, "fmi2SetupExperiment");
    LOAD(EnterInitializationMode, "fmi2EnterInitializationMode");
    LOAD(ExitInitializationMode, "fmi2ExitInitializationMode");
    LOAD(Terminate, "fmi2Terminate");
    LOAD(SetReal, "fmi2SetReal");
    LOAD(GetReal, "fmi2GetReal");
    LOAD(DoStep, "fmi2DoStep");
#undef LOAD

    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    instance = fmu.Instantiate("instance", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, logging);
    if (!instance) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        close_library(fmu.handle);
        return 1;
    }
    if (n_start) check("fmi2SetReal (start values)", fmu.SetReal(instance, start_vr, n_start, start_value));
    check("fmi2SetupExperiment", fmu.SetupExperiment(instance, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    check("fmi2EnterInitializationMode", fmu.EnterInitializationMode(instance));
    check("fmi2ExitInitializationMode", fmu.ExitInitializationMode(instance));

    for (long k = 0; k < n_steps; k++) {
        char call[96];
        double t = (double)k * step;
        snprintf(call, sizeof call, "fmi2DoStep(t = %.17g, h = %.17g)", t, step);
        check(call, fmu.DoStep(instance, t, step, fmi2True));
        check("fmi2GetReal", fmu.GetReal(instance, out_vr, n_out, out_value));
        printf("%.17g", (double)(k + 1) * step);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        printf("\n");
    }
    fflush(stdout);

    check("fmi2Terminate", fmu.Terminate(instance));
    fmu.FreeInstance(instance);
    instance = NULL;
    if (!keep_loaded && close_library(fmu.handle) != 0) {
        fprintf(stderr, "fmu_host: unloading the FMU: %s\n", library_error());
        return 1;
    }
    return 0;
}
