/*
 * status_shim.c - the FMU's binary: forwards every FMI 2.0 call to pythonfmu's wrapper library
 * (pythonfmu-export.so beside this file) and gives bad input the status FMI asks for.
 *
 * pythonfmu 0.7.0 has no way for Python code to return fmi2Error: an exception becomes fmi2Fatal
 * and also releases the Python instance (handle_py_exception -> cleanPyObject), so the next call
 * on it crashes. The project's slaves therefore never raise for bad input: they log the reason
 * with status fmi2Error through pythonfmu's log queue and return normally. This shim keeps
 * pythonfmu's logging always on, sees such a message during a call, and returns fmi2Error for that
 * call. Messages of status warning and worse always reach the host's logger; fmi2OK messages only
 * when the host turned logging on. Nothing else is changed; the cost is one indirect call.
 *
 * A second pythonfmu 0.7.0 defect is defused here too: its library keeps the Python state in a static
 * std::shared_ptr whose destructor is registered with __cxa_atexit, and a .fini_array function
 * (onLibraryUnload -> finalizePythonInterpreter) resets that same shared_ptr. At process exit the
 * atexit destructor runs first, the reset then works on a destroyed object: heap corruption
 * ("corrupted double-linked list") in every process that still has the library loaded at exit. The
 * shim registers its own atexit handler right after loading the library, so it runs earlier and
 * calls finalizePythonInterpreter while the shared_ptr is alive; what runs after finds it empty.
 * It registers it again after every instantiation and free: extension modules the model imports
 * (numpy, scipy) register static destructors of their own, and in a C host, where pythonfmu owns the
 * interpreter, Py_Finalize must run before those (exit handlers run last-registered first). The
 * handler is idempotent.
 *
 * Fast calls. pythonfmu's glue costs about 1.3 us per fmi2GetReal/SetReal/DoStep (a list and a
 * boxed int per value reference, a method looked up by its C name, its log buffer scanned with
 * four strings built per call): three times the C call itself, and with six such calls per step
 * a fifth of a closed-loop step. So after pythonfmu made an instance (fmi2Instantiate, fmi2Reset)
 * the shim asks the slave module (SLAVE_REGISTRY, set by the build) for that instance's bound
 * get_real, set_real and do_step and its log queue, and calls them itself: the same methods with
 * the same arguments pythonfmu would pass, the value references as a cached tuple, the GIL taken as
 * pythonfmu takes it. A message the call logged is delivered by pythonfmu itself (a zero-length
 * fmi2GetString drains its queue through its logger, so statuses and texts stay pythonfmu's). A
 * Python exception is fmi2Fatal with its text logged, as in pythonfmu; the instance then answers
 * fmi2Fatal to every further fast call. fmi2DoStep keeps the last successful time for
 * fmi2GetRealStatus. The Python C API is found with dlsym in the process (never linked: a C host
 * provides libpython, see tests/python_fmus/test_c_host.py); without it, with more than FAST_MAX_VR value
 * references, or with CLUTCH_FMU_FAST_CALLS=0 in the environment, every call goes through pythonfmu.
 *
 * The GUID. pythonfmu 0.7.0's library instantiates whatever fmuGUID the host passes (it never compares
 * it, and does not hand it to the Python slave). The build compiles the GUID of the FMU's
 * modelDescription.xml in (MODEL_GUID); fmi2Instantiate compares the host's with it first, and on a
 * difference logs an error naming both through the host's logger and returns NULL, before pythonfmu
 * or Python is touched.
 *
 * FMU states. pythonfmu 0.7.0's library takes any fmi2FMUstate as one of its Python objects: a freed
 * one or another instance's crashes the process. The shim keeps the states it handed out to each
 * instance (fmi2GetFMUstate, fmi2DeSerializeFMUstate) until fmi2FreeFMUstate, and refuses every other
 * pointer with fmi2Error before pythonfmu sees it. With fast calls, fmi2DeSerializeFMUstate first asks
 * the slave (state_bytes_problem) whether the bytes are a state it can restore: a refusal is fmi2Error
 * with the slave's reason (slave_base.py: format tag, checksum, own fields, values).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define INNER_LIBRARY "pythonfmu-export.so"

#ifndef MODEL_GUID
#error "MODEL_GUID: the GUID of the FMU's modelDescription.xml, -DMODEL_GUID=\"{...}\" (python_fmus/build.py)"
#endif

#ifndef SLAVE_REGISTRY
#define SLAVE_REGISTRY "" /* no fast calls */
#endif
#define FAST_MAX_VR 64

typedef struct PyObj PyObj; /* PyObject, opaque: only pointers pass through here */

typedef struct {
    PyObj *refs; /* tuple of ints, or NULL */
    size_t n;
    fmi2ValueReference vr[FAST_MAX_VR];
} VrCache;

typedef struct {
    PyObj *get_real, *set_real, *do_step, *log_queue, *state_problem;
    VrCache get_refs[2], set_refs[2];
    int next_get, next_set;
} Fast;

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int host_logging;
    int call_error;
    int fatal;
    fmi2Real last_successful_time;
    Fast *fast;
    fmi2FMUstate *states; /* the FMU states this instance handed out and did not free */
    size_t n_states, cap_states;
    char name[256];
} Shim;

/* The Python C API functions the fast calls use (stable ABI), found in the process at the first
 * instantiation. PyGILState_STATE is an enum: passed as int. */
static struct {
    int resolved, usable;
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    void (*IncRef)(PyObj *);
    void (*DecRef)(PyObj *);
    PyObj *(*Import_ImportModule)(const char *);
    PyObj *(*Object_CallMethod)(PyObj *, const char *, const char *, ...);
    PyObj *(*Object_CallObject)(PyObj *, PyObj *);
    PyObj *(*Object_Vectorcall)(PyObj *, PyObj *const *, size_t, PyObj *); /* 3.9+; else NULL */
    PyObj *(*Tuple_New)(long);
    int (*Tuple_SetItem)(PyObj *, long, PyObj *);
    PyObj *(*Tuple_GetItem)(PyObj *, long);
    long (*Tuple_Size)(PyObj *);
    long (*List_Size)(PyObj *);
    PyObj *(*List_GetItem)(PyObj *, long);
    PyObj *(*Long_FromUnsignedLong)(unsigned long);
    PyObj *(*Float_FromDouble)(double);
    PyObj *(*Bytes_FromStringAndSize)(const char *, long);
    double (*Float_AsDouble)(PyObj *);
    int (*Object_IsTrue)(PyObj *);
    PyObj *(*Err_Occurred)(void);
    void (*Err_Fetch)(PyObj **, PyObj **, PyObj **);
    PyObj *(*Object_Str)(PyObj *);
    const char *(*Unicode_AsUTF8)(PyObj *);
    void (*Err_Clear)(void);
    PyObj *none;
} py;

/* Every FMI 2.0 co-simulation function, once (X-macro). */
#define FMI2_FUNCTIONS(X) \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance) \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) \
    X(SetInteger) X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) \
    X(FreeFMUstate) X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate) \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives) \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus) \
    X(GetBooleanStatus) X(GetStringStatus)

static struct {
    void *handle;
#define SLOT(name) fmi2##name##TYPE *name;
    FMI2_FUNCTIONS(SLOT)
#undef SLOT
} lib;

typedef void finalize_function(void);
static finalize_function *finalize_python;

static void finalize_python_state(void)
{
    if (finalize_python) finalize_python();
}

static void arm_finalizer(void)
{
    if (finalize_python) atexit(finalize_python_state);
}

static const char *load_inner(void)
{
    static char error[8192];
    Dl_info info;
    char path[4096];
    if (lib.handle) return NULL;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return "cannot locate the FMU binary";
    strncpy(path, info.dli_fname, sizeof path - 64);
    path[sizeof path - 64] = '\0';
    char *slash = strrchr(path, '/');
    strcpy(slash ? slash + 1 : path, INNER_LIBRARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(error, sizeof error, "cannot load %s: %s", path, dlerror());
        return error;
    }
#define LOAD(name) lib.name = (fmi2##name##TYPE *)dlsym(h, "fmi2" #name); \
    if (!lib.name) { snprintf(error, sizeof error, "%s lacks fmi2" #name, path); return error; }
    FMI2_FUNCTIONS(LOAD)
#undef LOAD
    lib.handle = h;
    finalize_python = (finalize_function *)dlsym(h, "finalizePythonInterpreter");
    arm_finalizer(); /* before pythonfmu's own exit handlers */
    return NULL;
}

/* The logger given to pythonfmu: notes an fmi2Error message, forwards with '%' escaped. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char text[8192], escaped[16384];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (status == fmi2Error) s->call_error = 1;
    if (!s->host.logger || (status == fmi2OK && !s->host_logging)) return;
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    s->host.logger(s->host.componentEnvironment, instance, status, category, escaped);
}

static fmi2Status mapped(Shim *s, fmi2Status status)
{
    if (s->call_error && status < fmi2Error) status = fmi2Error;
    s->call_error = 0;
    return status;
}

/* -- fast calls (module comment) ------------------------------------------------------------------ */
static void resolve_python(void)
{
    if (py.resolved) return;
    py.resolved = 1;
    const char *off = getenv("CLUTCH_FMU_FAST_CALLS");
    if (!SLAVE_REGISTRY[0] || (off && strcmp(off, "0") == 0)) return;
#define FIND(field, symbol) \
    if (!(*(void **)(&py.field) = dlsym(RTLD_DEFAULT, symbol))) return;
    FIND(GILState_Ensure, "PyGILState_Ensure")
    FIND(GILState_Release, "PyGILState_Release")
    FIND(IncRef, "Py_IncRef")
    FIND(DecRef, "Py_DecRef")
    FIND(Import_ImportModule, "PyImport_ImportModule")
    FIND(Object_CallMethod, "PyObject_CallMethod")
    FIND(Object_CallObject, "PyObject_CallObject")
    FIND(Tuple_New, "PyTuple_New")
    FIND(Tuple_SetItem, "PyTuple_SetItem")
    FIND(Tuple_GetItem, "PyTuple_GetItem")
    FIND(Tuple_Size, "PyTuple_Size")
    FIND(List_Size, "PyList_Size")
    FIND(List_GetItem, "PyList_GetItem")
    FIND(Long_FromUnsignedLong, "PyLong_FromUnsignedLong")
    FIND(Float_FromDouble, "PyFloat_FromDouble")
    FIND(Bytes_FromStringAndSize, "PyBytes_FromStringAndSize")
    FIND(Float_AsDouble, "PyFloat_AsDouble")
    FIND(Object_IsTrue, "PyObject_IsTrue")
    FIND(Err_Occurred, "PyErr_Occurred")
    FIND(Err_Fetch, "PyErr_Fetch")
    FIND(Object_Str, "PyObject_Str")
    FIND(Unicode_AsUTF8, "PyUnicode_AsUTF8")
    FIND(Err_Clear, "PyErr_Clear")
    FIND(none, "_Py_NoneStruct")
#undef FIND
    *(void **)(&py.Object_Vectorcall) = dlsym(RTLD_DEFAULT, "PyObject_Vectorcall");
    py.usable = 1;
}

/* Drop the references to the instance's methods (GIL held by the caller). */
static void fast_drop(Shim *s)
{
    Fast *f = s->fast;
    if (!f) return;
    py.DecRef(f->get_real);
    py.DecRef(f->set_real);
    py.DecRef(f->do_step);
    py.DecRef(f->log_queue);
    py.DecRef(f->state_problem);
    for (int i = 0; i < 2; i++) {
        if (f->get_refs[i].refs) py.DecRef(f->get_refs[i].refs);
        if (f->set_refs[i].refs) py.DecRef(f->set_refs[i].refs);
    }
    free(f);
    s->fast = NULL;
}

/* After pythonfmu made the Python instance (on this thread): take its methods, or run without. */
static void fast_claim(Shim *s)
{
    resolve_python();
    if (!py.usable) return;
    int gil = py.GILState_Ensure();
    fast_drop(s);
    PyObj *module = py.Import_ImportModule(SLAVE_REGISTRY);
    PyObj *calls = module ? py.Object_CallMethod(module, "claim_fast_calls", NULL) : NULL;
    if (module) py.DecRef(module);
    Fast *f = NULL;
    if (calls && calls != py.none && py.Tuple_Size(calls) == 5 && (f = (Fast *)calloc(1, sizeof(Fast)))) {
        PyObj **slots[5] = {&f->get_real, &f->set_real, &f->do_step, &f->log_queue, &f->state_problem};
        for (long i = 0; i < 5; i++) {
            *slots[i] = py.Tuple_GetItem(calls, i);
            py.IncRef(*slots[i]);
        }
        s->fast = f;
    }
    if (calls) py.DecRef(calls);
    if (py.Err_Occurred()) py.Err_Clear(); /* no registry: pythonfmu's path */
    py.GILState_Release(gil);
}

/* Free the fast calls' references before pythonfmu frees (or replaces) the instance. */
static void fast_release(Shim *s)
{
    if (!s->fast) return;
    int gil = py.GILState_Ensure();
    fast_drop(s);
    py.GILState_Release(gil);
}

/* The value references as a tuple of ints, cached in one of two slots (borrowed; NULL on error). */
static PyObj *fast_refs(VrCache cache[2], int *next, const fmi2ValueReference vr[], size_t n)
{
    for (int i = 0; i < 2; i++)
        if (cache[i].refs && cache[i].n == n && memcmp(cache[i].vr, vr, n * sizeof vr[0]) == 0)
            return cache[i].refs;
    PyObj *refs = py.Tuple_New((long)n);
    if (!refs) return NULL;
    for (size_t i = 0; i < n; i++) {
        PyObj *item = py.Long_FromUnsignedLong(vr[i]);
        if (!item) {
            py.DecRef(refs);
            return NULL;
        }
        py.Tuple_SetItem(refs, (long)i, item);
    }
    VrCache *slot = &cache[*next];
    *next ^= 1;
    if (slot->refs) py.DecRef(slot->refs);
    slot->refs = refs;
    slot->n = n;
    memcpy(slot->vr, vr, n * sizeof vr[0]);
    return refs;
}

/* callable(a) or, with b, callable(a, b); the arguments borrowed. Vectorcall where this Python has
 * it (no argument tuple), else through a tuple. */
static PyObj *call_with(PyObj *callable, PyObj *a, PyObj *b)
{
    PyObj *argv[2] = {a, b};
    size_t n = b ? 2 : 1;
    if (py.Object_Vectorcall) return py.Object_Vectorcall(callable, argv, n, NULL);
    PyObj *args = py.Tuple_New((long)n);
    if (!args) return NULL;
    for (size_t i = 0; i < n; i++) {
        py.IncRef(argv[i]);
        py.Tuple_SetItem(args, (long)i, argv[i]);
    }
    PyObj *out = py.Object_CallObject(callable, args);
    py.DecRef(args);
    return out;
}

/* A Python exception in a fast call: its text logged as fmi2Fatal (GIL held), as pythonfmu does. */
static fmi2Status fast_fatal(Shim *s, const char *function)
{
    PyObj *type = NULL, *value = NULL, *trace = NULL;
    char text[2048];
    py.Err_Fetch(&type, &value, &trace);
    PyObj *str = (value || type) ? py.Object_Str(value ? value : type) : NULL;
    const char *utf8 = str ? py.Unicode_AsUTF8(str) : NULL;
    snprintf(text, sizeof text, "[%s] %s", function, utf8 ? utf8 : "Python error (no message)");
    if (str) py.DecRef(str);
    if (type) py.DecRef(type);
    if (value) py.DecRef(value);
    if (trace) py.DecRef(trace);
    py.Err_Clear();
    s->fatal = 1;
    shim_logger(s, s->name, fmi2Fatal, "logStatusFatal", "%s", text);
    return fmi2Fatal;
}

/* After a fast call: if it logged, let pythonfmu deliver the messages (a zero-length getString
 * runs only its log drain), then map the status like every forwarded call. */
static fmi2Status fast_finish(Shim *s, fmi2Status status, int logged)
{
    if (logged) {
        fmi2ValueReference none_vr = 0;
        fmi2String none_value = NULL;
        (void)lib.GetString(s->inner, &none_vr, 0, &none_value);
    }
    return mapped(s, status);
}

static fmi2Status fast_get_real(Shim *s, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Fast *f = s->fast;
    int gil = py.GILState_Ensure();
    PyObj *refs = fast_refs(f->get_refs, &f->next_get, vr, n);
    PyObj *out = refs ? call_with(f->get_real, refs, NULL) : NULL;
    long size = out ? py.List_Size(out) : -1; /* -1 with an exception if not a list */
    if (out && size == (long)n)
        for (size_t i = 0; i < n; i++) v[i] = py.Float_AsDouble(py.List_GetItem(out, (long)i));
    if (out) py.DecRef(out);
    if (py.Err_Occurred() || !out) {
        fmi2Status status = fast_fatal(s, "getReal");
        py.GILState_Release(gil);
        return status;
    }
    if (size != (long)n) {
        py.GILState_Release(gil);
        s->fatal = 1;
        shim_logger(s, s->name, fmi2Fatal, "logStatusFatal", "[getReal] get_real returned %ld values for %zu",
                    size, n);
        return fmi2Fatal;
    }
    int logged = py.List_Size(f->log_queue) > 0;
    py.GILState_Release(gil);
    return fast_finish(s, fmi2OK, logged);
}

static fmi2Status fast_set_real(Shim *s, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    Fast *f = s->fast;
    int gil = py.GILState_Ensure();
    PyObj *refs = fast_refs(f->set_refs, &f->next_set, vr, n);
    PyObj *values = refs ? py.Tuple_New((long)n) : NULL;
    PyObj *out = NULL;
    if (values) {
        int ok = 1;
        for (size_t i = 0; i < n && ok; i++) {
            PyObj *item = py.Float_FromDouble(v[i]);
            ok = item != NULL;
            if (ok) py.Tuple_SetItem(values, (long)i, item);
        }
        if (ok) out = call_with(f->set_real, refs, values);
        py.DecRef(values);
    }
    if (!out) {
        fmi2Status status = fast_fatal(s, "setReal");
        py.GILState_Release(gil);
        return status;
    }
    py.DecRef(out);
    int logged = py.List_Size(f->log_queue) > 0;
    py.GILState_Release(gil);
    return fast_finish(s, fmi2OK, logged);
}

static fmi2Status fast_do_step(Shim *s, fmi2Real t, fmi2Real h)
{
    Fast *f = s->fast;
    int gil = py.GILState_Ensure();
    PyObj *at = py.Float_FromDouble(t), *over = py.Float_FromDouble(h);
    PyObj *out = at && over ? call_with(f->do_step, at, over) : NULL;
    if (at) py.DecRef(at);
    if (over) py.DecRef(over);
    int ok = out ? py.Object_IsTrue(out) : -1;
    if (out) py.DecRef(out);
    if (ok < 0) {
        fmi2Status status = fast_fatal(s, "doStep");
        py.GILState_Release(gil);
        return status;
    }
    int logged = py.List_Size(f->log_queue) > 0;
    py.GILState_Release(gil);
    s->last_successful_time = ok ? t + h : t; /* as pythonfmu's cppfmu layer keeps it */
    return fast_finish(s, ok ? fmi2OK : fmi2Discard, logged);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    if (guid == NULL || strcmp(guid, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: GUID %s does not match this FMU's %s (its modelDescription.xml)",
                              guid ? guid : "(null)", MODEL_GUID);
        return NULL;
    }
    const char *problem = load_inner();
    if (problem) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError", "%s", problem);
        return NULL;
    }
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    if (functions) s->host = *functions;
    s->mine = s->host;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->host_logging = loggingOn;
    s->inner = lib.Instantiate(name, type, guid, resources, &s->mine, visible, fmi2True);
    if (!s->inner) {
        free(s);
        return NULL;
    }
    lib.SetDebugLogging(s->inner, fmi2True, 0, NULL); /* the shim must see every error message */
    s->call_error = 0;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "");
    fast_claim(s);
    arm_finalizer(); /* after the modules the instance imported */
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    Shim *s = (Shim *)c;
    if (!s) return;
    fast_release(s);
    lib.FreeInstance(s->inner);
    free(s->states);
    free(s);
    arm_finalizer();
}

#define S ((Shim *)c)
#define FORWARD(name, params, args) \
    fmi2Status fmi2##name params { if (!c) return fmi2Error; return mapped(S, lib.name args); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)n;
    (void)cats;
    if (!c) return fmi2Error;
    S->host_logging = on; /* pythonfmu's own logging stays on: errors must reach the shim */
    return fmi2OK;
}
FORWARD(SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1),
        (S->inner, td, tol, t0, sd, t1))
FORWARD(EnterInitializationMode, (fmi2Component c), (S->inner))
FORWARD(ExitInitializationMode, (fmi2Component c), (S->inner))
FORWARD(Terminate, (fmi2Component c), (S->inner))
FORWARD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (S->inner, vr, n, v))
FORWARD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (S->inner, vr, n, v))
FORWARD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (S->inner, vr, n, v))
FORWARD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
        (S->inner, vr, n, v))
FORWARD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
        (S->inner, vr, n, v))
FORWARD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
        (S->inner, vr, n, v))
FORWARD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]), (S->inner, u, nu, z, nz, du, dz))
FORWARD(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
        const fmi2Integer order[], const fmi2Real v[]), (S->inner, vr, n, order, v))
FORWARD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
        const fmi2Integer order[], fmi2Real v[]), (S->inner, vr, n, order, v))
FORWARD(CancelStep, (fmi2Component c), (S->inner))
FORWARD(GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (S->inner, k, v))
FORWARD(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (S->inner, k, v))
FORWARD(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (S->inner, k, v))
FORWARD(GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (S->inner, k, v))

/* -- the calls with a fast path, and the ones that must know of it --------------------------------- */
fmi2Status fmi2Reset(fmi2Component c)
{
    if (!c) return fmi2Error;
    fast_release(S); /* pythonfmu makes a new Python instance */
    fmi2Status status = mapped(S, lib.Reset(S->inner));
    S->fatal = 0;
    fast_claim(S);
    return status;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    if (!c) return fmi2Error;
    if (S->fatal) return fmi2Fatal;
    if (S->fast && n <= FAST_MAX_VR) return fast_get_real(S, vr, n, v);
    return mapped(S, lib.GetReal(S->inner, vr, n, v));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (!c) return fmi2Error;
    if (S->fatal) return fmi2Fatal;
    if (S->fast && n <= FAST_MAX_VR) return fast_set_real(S, vr, n, v);
    return mapped(S, lib.SetReal(S->inner, vr, n, v));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    if (!c) return fmi2Error;
    if (S->fatal) return fmi2Fatal;
    if (S->fast) return fast_do_step(S, t, h);
    fmi2Status status = lib.DoStep(S->inner, t, h, noSetPrior);
    if (status == fmi2OK) S->last_successful_time = t + h; /* pythonfmu's statuses, as fast_do_step */
    else if (status == fmi2Discard) S->last_successful_time = t;
    return mapped(S, status);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (!c) return fmi2Error;
    if (k == fmi2LastSuccessfulTime && v) { /* the shim sees every step, fast or not */
        *v = S->last_successful_time;
        return fmi2OK;
    }
    return mapped(S, lib.GetRealStatus(S->inner, k, v));
}

/* -- FMU states: pythonfmu takes any pointer for a state of its own (a Python object) and crashes on a
 * freed or foreign one, so the shim keeps the pointers it handed out to this instance and refuses
 * every other one with fmi2Error before pythonfmu sees it. -------------------------------------- */
static fmi2Status refuse(Shim *s, const char *function, const char *reason, const void *state)
{
    shim_logger(s, s->name, fmi2Error, "logStatusError", "%s: %s: FMU state %p %s", s->name, function, state,
                reason);
    s->call_error = 0;
    return fmi2Error;
}

static size_t state_index(const Shim *s, fmi2FMUstate state)
{
    for (size_t i = 0; i < s->n_states; i++)
        if (s->states[i] == state) return i;
    return (size_t)-1;
}

static int issued(const Shim *s, fmi2FMUstate state) { return state && state_index(s, state) != (size_t)-1; }

static int track(Shim *s, fmi2FMUstate state)
{
    if (!state || issued(s, state)) return 1;
    if (s->n_states == s->cap_states) {
        size_t cap = s->cap_states ? 2 * s->cap_states : 8;
        fmi2FMUstate *grown = (fmi2FMUstate *)realloc(s->states, cap * sizeof *grown);
        if (!grown) return 0;
        s->states = grown;
        s->cap_states = cap;
    }
    s->states[s->n_states++] = state;
    return 1;
}

static void untrack(Shim *s, fmi2FMUstate state)
{
    size_t i = state_index(s, state);
    if (i != (size_t)-1) s->states[i] = s->states[--s->n_states];
}

#define NOT_ISSUED "was not handed out by this instance (freed, or another instance's)"

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c) return fmi2Error;
    if (!st) return refuse(S, "fmi2GetFMUstate", "pointer is NULL", NULL);
    fmi2FMUstate old = *st;
    if (old && !issued(S, old)) return refuse(S, "fmi2GetFMUstate", NOT_ISSUED, old);
    fmi2Status status = mapped(S, lib.GetFMUstate(S->inner, st));
    if (status <= fmi2Warning) {
        if (old && *st != old) untrack(S, old);
        if (!track(S, *st)) return refuse(S, "fmi2GetFMUstate", "cannot be tracked (out of memory)", *st);
    }
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st)
{
    if (!c) return fmi2Error;
    if (!issued(S, st)) return refuse(S, "fmi2SetFMUstate", NOT_ISSUED, st);
    return mapped(S, lib.SetFMUstate(S->inner, st));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c) return fmi2Error;
    if (!st || !*st) return fmi2OK; /* FMI 2.0: a NULL state is ignored */
    if (!issued(S, *st)) return refuse(S, "fmi2FreeFMUstate", NOT_ISSUED, *st);
    fmi2FMUstate state = *st;
    fmi2Status status = mapped(S, lib.FreeFMUstate(S->inner, st));
    if (status <= fmi2Warning) {
        untrack(S, state);
        *st = NULL;
    }
    return status;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *size)
{
    if (!c) return fmi2Error;
    if (!issued(S, st)) return refuse(S, "fmi2SerializedFMUstateSize", NOT_ISSUED, st);
    return mapped(S, lib.SerializedFMUstateSize(S->inner, st, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t size)
{
    if (!c) return fmi2Error;
    if (!issued(S, st)) return refuse(S, "fmi2SerializeFMUstate", NOT_ISSUED, st);
    return mapped(S, lib.SerializeFMUstate(S->inner, st, b, size));
}

/* With fast calls, the slave checks the bytes first (format tag, checksum, its own fields and their
 * values): a refusal is fmi2Error with the slave's reason, and pythonfmu makes no state of them.
 * Without, pythonfmu's state of bad bytes is a marker fmi2SetFMUstate refuses (slave_base.py). */
static int bytes_refused(Shim *s, const fmi2Byte b[], size_t size)
{
    Fast *f = s->fast;
    if (!f || size > (size_t)0x7fffffff) return 0;
    int gil = py.GILState_Ensure();
    PyObj *data = py.Bytes_FromStringAndSize(b, (long)size);
    PyObj *out = data ? call_with(f->state_problem, data, NULL) : NULL;
    if (data) py.DecRef(data);
    int refused = out ? py.Object_IsTrue(out) : -1;
    if (out) py.DecRef(out);
    if (refused < 0) py.Err_Clear(); /* leave it to pythonfmu's path */
    int logged = py.List_Size(f->log_queue) > 0;
    py.GILState_Release(gil);
    if (refused > 0) (void)fast_finish(s, fmi2Error, logged);
    return refused > 0;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *st)
{
    if (!c) return fmi2Error;
    if (!st || (!b && size)) return refuse(S, "fmi2DeSerializeFMUstate", "or its bytes are NULL", NULL);
    fmi2FMUstate old = *st;
    if (old && !issued(S, old)) return refuse(S, "fmi2DeSerializeFMUstate", NOT_ISSUED, old);
    if (bytes_refused(S, b, size)) return fmi2Error;
    fmi2Status status = mapped(S, lib.DeSerializeFMUstate(S->inner, b, size, st));
    if (status <= fmi2Warning) {
        if (old && *st != old) untrack(S, old);
        if (!track(S, *st)) return refuse(S, "fmi2DeSerializeFMUstate", "cannot be tracked (out of memory)", *st);
    }
    return status;
}
