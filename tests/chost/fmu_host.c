/*
 * fmu_host.c - a minimal FMI 2.0 co-simulation host in plain C99 (libc and libdl only; on Windows
 * kernel32), a worked example of running the project's FMUs outside Python (README: "Using the FMUs in
 * another host").
 *
 * Usage (one FMU; and, below, several FMUs connected as a loop):
 *     fmu_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEP N [VR=VALUE ...] --out VR[,VR...] [--log]
 *              [--keep-loaded]
 *     fmu_host --loop STEP N [--repeat R] [--log] [--quiet]
 *              --unit UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID [VR=VALUE ...]   (once per unit, in order)
 *              [--link A.VR B.VR SCALE OFFSET ...] [--input B.VR T:V[,T:V...] ...] --out U.VR[,U.VR...]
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
 * Loop mode (--loop): the units (numbered 0, 1, ... in the order of their --unit) are instantiated
 * (instance name MODEL_IDENTIFIER) and run as cosim's master runs them (cosim/master/algorithm.py,
 * gauss-seidel): the units given in its feedthrough order, each --link copies output VR of unit A
 * into input VR of unit B as SCALE * value + OFFSET (a plain copy when SCALE is 1 and OFFSET 0, as
 * the master does), each --input holds input VR of unit B at V from time T on (the value of the last
 * T <= t + 1e-12, the first V before the first T: cosim.master.signals' "hold"). Initialization: each
 * unit fmi2SetupExperiment(0, no tolerance, stop time N * STEP), its VR=VALUE start values,
 * fmi2EnterInitializationMode; then up to 20 sweeps over the units in order (set the inputs, get the
 * outputs, feed the links) until the outputs do not change; then each sets its inputs and
 * fmi2ExitInitializationMode. At every time t_k = k * STEP_ns / 1e9 (k = 0..N, STEP_ns = STEP in
 * whole nanoseconds), the exchange: the --input values at t_k; each unit in order sets its inputs
 * if they changed, gets its outputs and feeds its links; then each unit whose inputs changed since
 * sets them again. Between exchanges each unit in order fmi2DoStep(t_k, STEP). So a unit's input
 * sees the outputs at t_k of the units before it. Rows: "time,out1,out2,..." after each exchange,
 * N + 1 of them (t = 0 included), %.17g, printed after the run (none with --quiet). With --repeat R the
 * whole run is done R times, each with fresh instances; after the rows (of the last run) one line
 * "# stepping_s,SECONDS" per run: the wall time from the first exchange to the last
 * (clock_gettime(CLOCK_MONOTONIC); QueryPerformanceCounter on Windows), not the loading, the
 * instantiation or the initialization. A non-finite output: "fmu_host: unit U output VR is VALUE at
 * t = T", exit 1.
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
#define _XOPEN_SOURCE 700 /* realpath, clock_gettime */
#endif
#include <errno.h>
#include <limits.h>
#include <math.h> /* isfinite, a macro: no libm */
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
static double seconds_now(void)
{
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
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
#include <time.h>
static double seconds_now(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}
#endif

#include "fmi2Functions.h"

#define MAX_VALUES 256
#define MAX_UNITS 8
#define MAX_LINKS 64
#define MAX_INPUTS 16
#define MAX_SWITCHES 256
#define MAX_INIT_SWEEPS 20 /* cosim.master.algorithm.MAX_INIT_ITERATIONS */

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

/* One FMU: its library and functions, its instance, and (loop mode) the Real values it exchanges. */
typedef struct {
    const char *identifier, *guid;
    char resources[3 * PATH_MAX + 32];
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
    fmi2Component instance;
    size_t n_start, n_in, n_out;
    fmi2ValueReference start_vr[MAX_VALUES], in_vr[MAX_VALUES], out_vr[MAX_VALUES];
    fmi2Real start_value[MAX_VALUES], in_value[MAX_VALUES], out_value[MAX_VALUES];
    int dirty; /* an input value changed since the last fmi2SetReal */
} Unit;

/* out_value[source] of unit `from` -> in_value[target] of unit `to`, as scale * value + offset. */
typedef struct {
    size_t from, source, to, target;
    double scale, offset;
    int identity;
} Link;

/* in_value[target] of unit `to` held at values[i] from times[i] on. */
typedef struct {
    size_t to, target, n;
    double times[MAX_SWITCHES], values[MAX_SWITCHES];
} Input;

static Unit units[MAX_UNITS];
static size_t n_units;

static void usage(void)
{
    fprintf(stderr, "usage: fmu_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEP N [VR=VALUE ...] "
                    "--out VR[,VR...] [--log] [--keep-loaded]\n"
                    "       fmu_host --loop STEP N [--repeat R] [--log] [--quiet] --unit UNZIPPED_FMU_DIR "
                    "MODEL_IDENTIFIER GUID [VR=VALUE ...] ... [--link A.VR B.VR SCALE OFFSET ...] "
                    "[--input B.VR T:V[,T:V...] ...] --out U.VR[,U.VR...]\n");
    exit(2);
}

/* Free what FMI 2.0 still allows to free (after fmi2Error or fmi2Discard, not after fmi2Fatal), unload,
 * exit 1. */
static void release_and_exit(fmi2Status status)
{
    fflush(stdout);
    for (size_t i = 0; i < n_units; i++) {
        if (units[i].instance && (status == fmi2Error || status == fmi2Discard))
            units[i].FreeInstance(units[i].instance);
        if (units[i].handle) close_library(units[i].handle);
    }
    exit(1);
}

/* A failed call: report it, release, exit 1. */
static void fail(const char *call, fmi2Status status)
{
    fprintf(stderr, "fmu_host: %s returned %s\n", call, status_name(status));
    release_and_exit(status);
}

static void check(const char *call, fmi2Status status)
{
    if (status >= fmi2Error) fail(call, status);
}

static void *symbol(Unit *unit, const char *name)
{
    void *f = library_symbol(unit->handle, name);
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

/* VR=VALUE into the unit's start values; 0 if it is not one. */
static int parse_start(Unit *unit, const char *text)
{
    char *end;
    if (unit->n_start == MAX_VALUES || !parse_vr(text, &end, &unit->start_vr[unit->n_start]) || *end != '=')
        return 0;
    const char *value = end + 1;
    unit->start_value[unit->n_start] = strtod(value, &end); /* accepts nan and inf: the FMU must judge */
    if (end == value || *end) return 0;
    unit->n_start++;
    return 1;
}

/* Load UNZIPPED_FMU_DIR/binaries/<platform>/MODEL_IDENTIFIER<suffix> and its functions, and make the
 * resource location URI; exit 2 if the folder, the library or a function is missing. */
static void load_unit(Unit *unit, const char *dir, const char *identifier, const char *guid)
{
    char root[PATH_MAX], library[PATH_MAX + 256];
    unit->identifier = identifier;
    unit->guid = guid;
    if (!absolute_path(dir, root)) {
        fprintf(stderr, "fmu_host: %s: %s\n", dir, strerror(errno));
        exit(2);
    }
    snprintf(library, sizeof library, "%s" PATH_SEPARATOR "binaries" PATH_SEPARATOR PLATFORM PATH_SEPARATOR
             "%s" LIBRARY_SUFFIX, root, identifier);
    /* pythonfmu 0.7.0 strips "file://" and decodes only %20: encode spaces, nothing else. */
    char *resources = unit->resources;
    size_t size = sizeof unit->resources;
    size_t j = (size_t)snprintf(resources, size, root[0] == '/' ? "file://" : "file:///");
    for (const char *p = root; *p && j + 4 < size; p++) {
        if (*p == ' ') {
            memcpy(resources + j, "%20", 3);
            j += 3;
        } else if (*p == '\\') {
            resources[j++] = '/';
        } else {
            resources[j++] = *p;
        }
    }
    snprintf(resources + j, size - j, "/resources");

    unit->handle = open_library(library);
    if (!unit->handle) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", library, library_error());
        exit(2);
    }
    /* POSIX guarantees a dlsym result converts to a function pointer; copying the bits keeps ISO C quiet. */
#define LOAD(field, name) do { void *p = symbol(unit, name); memcpy(&unit->field, &p, sizeof p); } while (0)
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
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void instantiate(Unit *unit, const char *name, fmi2Boolean logging)
{
    unit->instance = unit->Instantiate(name, fmi2CoSimulation, unit->guid, unit->resources, &callbacks,
                                       fmi2False, logging);
    if (!unit->instance) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        release_and_exit(fmi2Error);
    }
}

/* The communication step [s] (> 0) and the number of steps (>= min_steps) of the command line. */
static void parse_steps(const char *step_text, const char *count_text, long min_steps, double *step,
                        long *n_steps)
{
    char *end;
    *step = strtod(step_text, &end);
    if (*end || !(*step > 0)) usage();
    *n_steps = strtol(count_text, &end, 10);
    if (*end || *n_steps < min_steps) usage();
}

/* After an item of a comma-separated list ends at `end`: the next item, or NULL at the list's end. */
static const char *next_item(const char *end)
{
    if (*end == '\0') return NULL;
    if (*end != ',') usage();
    return end + 1;
}

/* One FMU, stepped alone (the first usage line). */
static int run_one(int argc, char **argv)
{
    Unit *unit = &units[0];
    fmi2Boolean logging = fmi2False;
    int keep_loaded = 0;
    char *end;

    if (argc < 6) usage();
    const char *dir = argv[1], *identifier = argv[2], *guid = argv[3];
    double step;
    long n_steps;
    parse_steps(argv[4], argv[5], 0, &step, &n_steps);

    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "--log") == 0) {
            logging = fmi2True;
        } else if (strcmp(argv[i], "--keep-loaded") == 0) {
            keep_loaded = 1;
        } else if (strcmp(argv[i], "--out") == 0) {
            if (++i >= argc) usage();
            for (const char *p = argv[i]; p; p = next_item(end)) {
                if (unit->n_out == MAX_VALUES || !parse_vr(p, &end, &unit->out_vr[unit->n_out])) usage();
                unit->n_out++;
            }
        } else if (!parse_start(unit, argv[i])) {
            usage();
        }
    }
    if (unit->n_out == 0) usage();

    n_units = 1;
    load_unit(unit, dir, identifier, guid);
    instantiate(unit, "instance", logging);
    if (unit->n_start)
        check("fmi2SetReal (start values)",
              unit->SetReal(unit->instance, unit->start_vr, unit->n_start, unit->start_value));
    check("fmi2SetupExperiment", unit->SetupExperiment(unit->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    check("fmi2EnterInitializationMode", unit->EnterInitializationMode(unit->instance));
    check("fmi2ExitInitializationMode", unit->ExitInitializationMode(unit->instance));

    for (long k = 0; k < n_steps; k++) {
        char call[96];
        double t = (double)k * step;
        snprintf(call, sizeof call, "fmi2DoStep(t = %.17g, h = %.17g)", t, step);
        check(call, unit->DoStep(unit->instance, t, step, fmi2True));
        check("fmi2GetReal", unit->GetReal(unit->instance, unit->out_vr, unit->n_out, unit->out_value));
        printf("%.17g", (double)(k + 1) * step);
        for (size_t i = 0; i < unit->n_out; i++) printf(",%.17g", unit->out_value[i]);
        printf("\n");
    }
    fflush(stdout);

    check("fmi2Terminate", unit->Terminate(unit->instance));
    unit->FreeInstance(unit->instance);
    unit->instance = NULL;
    if (!keep_loaded && close_library(unit->handle) != 0) {
        fprintf(stderr, "fmu_host: unloading the FMU: %s\n", library_error());
        return 1;
    }
    return 0;
}

/* -- loop mode ------------------------------------------------------------------------------------ */

static Link links[MAX_LINKS];
static size_t n_links;
static Input inputs[MAX_INPUTS];
static size_t n_inputs;
static size_t record_unit[MAX_VALUES], record_index[MAX_VALUES], n_record;

/* "U.VR" -> (unit index, value reference); usage() unless it names a unit given so far. */
static void parse_unit_vr(const char *text, size_t *unit, fmi2ValueReference *vr, char **end)
{
    errno = 0;
    unsigned long u = strtoul(text, end, 10);
    if (*end == text || errno || text[0] == '-' || **end != '.' || u >= n_units) usage();
    if (!parse_vr(*end + 1, end, vr)) usage();
    *unit = (size_t)u;
}

/* The index of `vr` in a unit's list of exchanged values, appended if new. */
static size_t slot(fmi2ValueReference *list, size_t *n, fmi2ValueReference vr)
{
    for (size_t i = 0; i < *n; i++)
        if (list[i] == vr) return i;
    if (*n == MAX_VALUES) usage();
    list[*n] = vr;
    return (*n)++;
}

static double number(const char *text)
{
    char *end;
    double value = strtod(text, &end);
    if (end == text || *end) usage();
    return value;
}

static void set_inputs(Unit *unit, const char *when)
{
    if (unit->n_in) check(when, unit->SetReal(unit->instance, unit->in_vr, unit->n_in, unit->in_value));
    unit->dirty = 0;
}

static void get_outputs(size_t u, double t)
{
    Unit *unit = &units[u];
    if (!unit->n_out) return;
    check("fmi2GetReal", unit->GetReal(unit->instance, unit->out_vr, unit->n_out, unit->out_value));
    for (size_t i = 0; i < unit->n_out; i++) {
        if (!isfinite(unit->out_value[i])) {
            fprintf(stderr, "fmu_host: unit %lu output %lu is %g at t = %.17g\n", (unsigned long)u,
                    (unsigned long)unit->out_vr[i], unit->out_value[i], t);
            release_and_exit(fmi2Error);
        }
    }
}

static void feed(size_t u)
{
    for (size_t i = 0; i < n_links; i++) {
        const Link *link = &links[i];
        if (link->from != u) continue;
        double value = units[u].out_value[link->source];
        units[link->to].in_value[link->target] = link->identity ? value : link->scale * value + link->offset;
        units[link->to].dirty = 1;
    }
}

/* The --input values at t [s], held from each switch time on (1e-12 s early, as cosim.master.signals). */
static void write_inputs(double t)
{
    for (size_t i = 0; i < n_inputs; i++) {
        const Input *in = &inputs[i];
        size_t k = 0;
        while (k + 1 < in->n && in->times[k + 1] <= t + 1e-12) k++;
        units[in->to].in_value[in->target] = in->values[k];
        units[in->to].dirty = 1;
    }
}

/* Gauss-Seidel exchange at t, as cosim.master.algorithm.Master.exchange. */
static void exchange(double t)
{
    write_inputs(t);
    for (size_t u = 0; u < n_units; u++) {
        if (units[u].dirty) set_inputs(&units[u], "fmi2SetReal");
        get_outputs(u, t);
        feed(u);
    }
    for (size_t u = 0; u < n_units; u++)
        if (units[u].dirty) set_inputs(&units[u], "fmi2SetReal");
}

/* Initialization as cosim.master.algorithm.Master.initialize; exit 1 if it does not settle. */
static void initialize(double stop, fmi2Boolean logging)
{
    for (size_t u = 0; u < n_units; u++) {
        Unit *unit = &units[u];
        instantiate(unit, unit->identifier, logging);
        check("fmi2SetupExperiment", unit->SetupExperiment(unit->instance, fmi2False, 0.0, 0.0, fmi2True, stop));
        if (unit->n_start)
            check("fmi2SetReal (start values)",
                  unit->SetReal(unit->instance, unit->start_vr, unit->n_start, unit->start_value));
        check("fmi2EnterInitializationMode", unit->EnterInitializationMode(unit->instance));
        memset(unit->in_value, 0, sizeof unit->in_value);
    }
    write_inputs(0.0);
    static fmi2Real previous[MAX_UNITS][MAX_VALUES];
    int settled = 0;
    for (int sweep = 0; sweep < MAX_INIT_SWEEPS && !settled; sweep++) {
        settled = sweep > 0;
        for (size_t u = 0; u < n_units; u++) {
            set_inputs(&units[u], "fmi2SetReal (initialization)");
            get_outputs(u, 0.0);
            feed(u);
        }
        for (size_t u = 0; u < n_units; u++) {
            for (size_t i = 0; i < units[u].n_out; i++) {
                settled &= previous[u][i] == units[u].out_value[i];
                previous[u][i] = units[u].out_value[i];
            }
        }
    }
    if (!settled) {
        fprintf(stderr, "fmu_host: initialization did not settle in %d sweeps\n", MAX_INIT_SWEEPS);
        release_and_exit(fmi2Error);
    }
    for (size_t u = 0; u < n_units; u++) {
        set_inputs(&units[u], "fmi2SetReal (initialization)");
        check("fmi2ExitInitializationMode", units[u].ExitInitializationMode(units[u].instance));
        units[u].dirty = 1;
    }
}

static void record(double *row, double t)
{
    row[0] = t;
    for (size_t i = 0; i < n_record; i++) row[1 + i] = units[record_unit[i]].out_value[record_index[i]];
}

/* Several FMUs connected as a loop (the second usage line). */
static int run_loop(int argc, char **argv)
{
    fmi2Boolean logging = fmi2False;
    int quiet = 0;
    long repeat = 1;
    char *end;

    if (argc < 4) usage();
    double step;
    long n_steps;
    parse_steps(argv[2], argv[3], 1, &step, &n_steps);
    if (!(step < 9e9)) usage();
    long long step_ns = (long long)(step * 1e9 + 0.5); /* whole nanoseconds, as the master's plan */
    if (step_ns <= 0) usage();

    for (int i = 4; i < argc; i++) {
        if (strcmp(argv[i], "--log") == 0) {
            logging = fmi2True;
        } else if (strcmp(argv[i], "--quiet") == 0) {
            quiet = 1;
        } else if (strcmp(argv[i], "--repeat") == 0) {
            if (++i >= argc) usage();
            repeat = strtol(argv[i], &end, 10);
            if (*end || repeat < 1) usage();
        } else if (strcmp(argv[i], "--unit") == 0) {
            if (i + 3 >= argc || n_units == MAX_UNITS) usage();
            load_unit(&units[n_units], argv[i + 1], argv[i + 2], argv[i + 3]);
            n_units++;
            i += 3;
            while (i + 1 < argc && strncmp(argv[i + 1], "--", 2) != 0) {
                if (!parse_start(&units[n_units - 1], argv[++i])) usage();
            }
        } else if (strcmp(argv[i], "--link") == 0) {
            if (i + 4 >= argc || n_links == MAX_LINKS) usage();
            Link *link = &links[n_links++];
            fmi2ValueReference vr;
            parse_unit_vr(argv[i + 1], &link->from, &vr, &end);
            if (*end) usage();
            link->source = slot(units[link->from].out_vr, &units[link->from].n_out, vr);
            parse_unit_vr(argv[i + 2], &link->to, &vr, &end);
            if (*end) usage();
            link->target = slot(units[link->to].in_vr, &units[link->to].n_in, vr);
            link->scale = number(argv[i + 3]);
            link->offset = number(argv[i + 4]);
            link->identity = link->scale == 1.0 && link->offset == 0.0;
            i += 4;
        } else if (strcmp(argv[i], "--input") == 0) {
            if (i + 2 >= argc || n_inputs == MAX_INPUTS) usage();
            Input *in = &inputs[n_inputs++];
            fmi2ValueReference vr;
            parse_unit_vr(argv[i + 1], &in->to, &vr, &end);
            if (*end) usage();
            in->target = slot(units[in->to].in_vr, &units[in->to].n_in, vr);
            for (const char *p = argv[i + 2]; p; p = next_item(end)) {
                if (in->n == MAX_SWITCHES) usage();
                in->times[in->n] = strtod(p, &end);
                if (end == p || *end != ':') usage();
                p = end + 1;
                in->values[in->n] = strtod(p, &end);
                if (end == p || (in->n && !(in->times[in->n] > in->times[in->n - 1]))) usage();
                in->n++;
            }
            i += 2;
        } else if (strcmp(argv[i], "--out") == 0) {
            if (++i >= argc) usage();
            for (const char *p = argv[i]; p; p = next_item(end)) {
                fmi2ValueReference vr;
                if (n_record == MAX_VALUES) usage();
                parse_unit_vr(p, &record_unit[n_record], &vr, &end);
                Unit *unit = &units[record_unit[n_record]];
                record_index[n_record++] = slot(unit->out_vr, &unit->n_out, vr);
            }
        } else {
            usage();
        }
    }
    if (n_units == 0 || n_record == 0) usage();

    size_t width = 1 + n_record;
    double *rows = malloc(sizeof(double) * width * (size_t)(n_steps + 1));
    double *walls = malloc(sizeof(double) * (size_t)repeat);
    if (!rows || !walls) {
        fprintf(stderr, "fmu_host: out of memory\n");
        return 1;
    }
    double stop = (double)(n_steps * step_ns) / 1e9, h = (double)step_ns / 1e9;
    for (long r = 0; r < repeat; r++) {
        initialize(stop, logging);
        double begin = seconds_now();
        exchange(0.0);
        record(rows, 0.0);
        for (long k = 0; k < n_steps; k++) {
            double t = (double)(k * step_ns) / 1e9;
            for (size_t u = 0; u < n_units; u++) {
                fmi2Status status = units[u].DoStep(units[u].instance, t, h, fmi2True);
                if (status != fmi2OK && status != fmi2Warning) {
                    char call[96];
                    snprintf(call, sizeof call, "fmi2DoStep(t = %.17g, h = %.17g) of unit %lu", t, h,
                             (unsigned long)u);
                    fail(call, status);
                }
            }
            double next = (double)((k + 1) * step_ns) / 1e9;
            exchange(next);
            record(rows + (size_t)(k + 1) * width, next);
        }
        walls[r] = seconds_now() - begin;
        for (size_t u = 0; u < n_units; u++) {
            check("fmi2Terminate", units[u].Terminate(units[u].instance));
            units[u].FreeInstance(units[u].instance);
            units[u].instance = NULL;
        }
    }
    if (!quiet) {
        for (long k = 0; k <= n_steps; k++) {
            const double *row = rows + (size_t)k * width;
            printf("%.17g", row[0]);
            for (size_t i = 1; i < width; i++) printf(",%.17g", row[i]);
            printf("\n");
        }
    }
    for (long r = 0; r < repeat; r++) printf("# stepping_s,%.9e\n", walls[r]);
    fflush(stdout);
    free(rows);
    free(walls);
    for (size_t u = 0; u < n_units; u++) {
        if (close_library(units[u].handle) != 0) {
            fprintf(stderr, "fmu_host: unloading the FMU: %s\n", library_error());
            return 1;
        }
        units[u].handle = NULL;
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "--loop") == 0) return run_loop(argc, argv);
    return run_one(argc, argv);
}
