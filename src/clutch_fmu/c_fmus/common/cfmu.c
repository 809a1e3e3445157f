/*
 * cfmu.c: every FMI 2.0 co-simulation function for a model written against cfmu.h.
 *
 * Phases (FMI 2.0 section 4.2.4): instantiated -> initialization mode -> step mode -> terminated.
 * A refused call (a failed check, a call out of phase, a bad step size or start time) logs and returns
 * fmi2Error and leaves the instance where it was: it stays usable. Only a failure of the model itself
 * (its setup, step or outputs function returned non-zero: `fail_model`) moves the instance to the
 * error phase. There only the get functions, fmi2Reset, fmi2FreeInstance and the FMU-state functions
 * other than fmi2GetFMUstate are allowed (fmi2SetFMUstate returns to the phase of a saved state).
 * Every set is checked: the variable exists and has the type of the call, its causality may be set
 * in the current phase (parameters before step mode unless tunable, inputs after instantiation),
 * the value is finite and within [min, max]. A failed check logs one line naming the function, the
 * variable and the reason, and returns fmi2Error.
 */

#include "cfmu.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *PHASE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated",
                                    "error"};

/* -- logging --------------------------------------------------------------------------------------- */
static void deliver(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                    const char *category, const char *fmt, va_list args)
{
    char raw[600], escaped[1200];
    size_t k = 0;
    if (cb == NULL || cb->logger == NULL) return;
    vsnprintf(raw, sizeof raw, fmt, args);
    for (const char *p = raw; *p != '\0' && k + 2 < sizeof escaped; p++) { /* the logger formats */
        if (*p == '%') escaped[k++] = '%';
        escaped[k++] = *p;
    }
    escaped[k] = '\0';
    cb->logger(cb->componentEnvironment, name != NULL ? name : CFMU_MODEL_IDENTIFIER, status, category,
               escaped);
}

void cfmu_error(CfmuInstance *c, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    deliver(&c->cb, c->name, fmi2Error, "logStatusError", fmt, args);
    va_end(args);
}

void cfmu_warning(CfmuInstance *c, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    deliver(&c->cb, c->name, fmi2Warning, "logStatusWarning", fmt, args);
    va_end(args);
}

void cfmu_info(CfmuInstance *c, const char *fmt, ...)
{
    va_list args;
    if (!c->logging) return;
    va_start(args, fmt);
    deliver(&c->cb, c->name, fmi2OK, "logAll", fmt, args);
    va_end(args);
}

static fmi2Status fail(CfmuInstance *c, const char *function, const char *fmt, ...)
    __attribute__((format(gnu_printf, 3, 4)));

/* Log "function: reason" and return fmi2Error; the phase does not change (`fail_model` is what puts
 * the instance into the error phase, when its state is no longer meaningful). */
static fmi2Status fail(CfmuInstance *c, const char *function, const char *fmt, ...)
{
    char reason[500];
    va_list args;
    va_start(args, fmt);
    vsnprintf(reason, sizeof reason, fmt, args);
    va_end(args);
    cfmu_error(c, "%s: %s", function, reason);
    return fmi2Error;
}

static fmi2Status fail_model(CfmuInstance *c)
{
    c->phase = CFMU_ERROR;
    return fmi2Error;
}

/* The phases (bit set) a function may be called in. */
#define IN(p) (1u << (p))
static int allowed(CfmuInstance *c, const char *function, unsigned phases)
{
    if (c == NULL) return 0;
    if (phases & IN(c->phase)) return 1;
    fail(c, function, "not allowed in phase %s", PHASE_NAMES[c->phase]);
    return 0;
}

/* -- instance -------------------------------------------------------------------------------------- */
static void reset_values(CfmuInstance *c)
{
    for (size_t k = 0; k < CFMU_N_VARIABLES; k++) c->v[k] = CFMU_VARIABLES[k].start;
    memset(c->m, 0, cfmu_model_size());
    c->time = 0.0;
    c->dirty = 1;
    c->phase = CFMU_INSTANTIATED;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    CfmuInstance probe = {0};
    CfmuInstance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions != NULL) probe.cb = *functions;
    probe.name = (char *)instanceName;
    if (instanceName == NULL || instanceName[0] == '\0') {
        fail(&probe, "fmi2Instantiate", "missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(&probe, "fmi2Instantiate", "%s is a co-simulation FMU only (fmuType must be fmi2CoSimulation)",
             CFMU_MODEL_IDENTIFIER);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, CFMU_GUID) != 0) {
        fail(&probe, "fmi2Instantiate", "GUID %s does not match this binary's %s", fmuGUID ? fmuGUID : "(null)",
             CFMU_GUID);
        return NULL;
    }
    c = (CfmuInstance *)calloc(1, sizeof *c);
    if (c != NULL) c->m = (CfmuModel *)calloc(1, cfmu_model_size() ? cfmu_model_size() : 1);
    if (c != NULL) c->name = (char *)malloc(strlen(instanceName) + 1);
    if (c == NULL || c->m == NULL || c->name == NULL) {
        if (c != NULL) {
            free(c->m);
            free(c->name);
            free(c);
        }
        fail(&probe, "fmi2Instantiate", "out of memory");
        return NULL;
    }
    strcpy(c->name, instanceName);
    c->cb = probe.cb;
    c->logging = loggingOn;
    reset_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (c == NULL) return;
    free(c->m);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    CfmuInstance *c = (CfmuInstance *)component;
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    c->logging = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CfmuInstance *c = (CfmuInstance *)component;
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(c, "fmi2SetupExperiment", IN(CFMU_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment", "start time %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, "fmi2SetupExperiment", "stop time %g s is before the start time %g s", stopTime, startTime);
    c->time = startTime;
    return fmi2OK;
}

/* Run the model's setup if a value changed since it last ran. */
static fmi2Status setup(CfmuInstance *c, const char *function)
{
    if (!c->dirty) return fmi2OK;
    if (cfmu_model_setup(c) != 0) {
        cfmu_error(c, "%s: the model's initialization failed (see the message before)", function);
        return fail_model(c);
    }
    c->dirty = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (!allowed(c, "fmi2EnterInitializationMode", IN(CFMU_INSTANTIATED))) return fmi2Error;
    c->phase = CFMU_INIT_MODE;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (!allowed(c, "fmi2ExitInitializationMode", IN(CFMU_INIT_MODE))) return fmi2Error;
    if (setup(c, "fmi2ExitInitializationMode") != fmi2OK) return fmi2Error;
    c->phase = CFMU_STEP_MODE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (!allowed(c, "fmi2Terminate", IN(CFMU_STEP_MODE) | IN(CFMU_INIT_MODE))) return fmi2Error;
    c->phase = CFMU_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (c == NULL) return fmi2Error;
    reset_values(c);
    return fmi2OK;
}

/* -- get and set ----------------------------------------------------------------------------------- */
static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean"};

/* The variable of `vr` if it has `type`; else log and NULL. */
static const CfmuVariable *variable(CfmuInstance *c, const char *function, fmi2ValueReference vr, CfmuType type)
{
    if (vr >= CFMU_N_VARIABLES) {
        fail(c, function, "value reference %u is not a variable of %s", (unsigned)vr, CFMU_MODEL_IDENTIFIER);
        return NULL;
    }
    if (CFMU_VARIABLES[vr].type != type) {
        fail(c, function, "value reference %u (%s) is not a %s variable but %s", (unsigned)vr,
             CFMU_VARIABLES[vr].name, TYPE_NAMES[type], TYPE_NAMES[CFMU_VARIABLES[vr].type]);
        return NULL;
    }
    return &CFMU_VARIABLES[vr];
}

static fmi2Status get(CfmuInstance *c, const char *function, const fmi2ValueReference vr[], size_t nvr,
                      CfmuType type, double out[])
{
    if (!allowed(c, function, IN(CFMU_INIT_MODE) | IN(CFMU_STEP_MODE) | IN(CFMU_TERMINATED) | IN(CFMU_ERROR)))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || out == NULL)) return fail(c, function, "null array");
    for (size_t k = 0; k < nvr; k++)
        if (variable(c, function, vr[k], type) == NULL) return fmi2Error;
    if (c->phase == CFMU_INIT_MODE && setup(c, function) != fmi2OK) return fmi2Error;
    if (c->phase == CFMU_STEP_MODE && c->dirty) {
        if (cfmu_model_outputs(c) != 0) {
            cfmu_error(c, "%s: computing the outputs from the inputs failed (see the message before)", function);
            return fail_model(c);
        }
        c->dirty = 0;
    }
    for (size_t k = 0; k < nvr; k++) out[k] = c->v[vr[k]];
    return fmi2OK;
}

static fmi2Status set(CfmuInstance *c, const char *function, const fmi2ValueReference vr[], size_t nvr,
                      CfmuType type, const double in[])
{
    if (!allowed(c, function, IN(CFMU_INSTANTIATED) | IN(CFMU_INIT_MODE) | IN(CFMU_STEP_MODE)))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || in == NULL)) return fail(c, function, "null array");
    for (size_t k = 0; k < nvr; k++) { /* check all first: a refused call changes nothing */
        const CfmuVariable *var = variable(c, function, vr[k], type);
        if (var == NULL) return fmi2Error;
        if (var->causality != CFMU_PARAMETER && var->causality != CFMU_INPUT)
            return fail(c, function, "%s is not an input or a parameter: it cannot be set", var->name);
        if (var->causality == CFMU_PARAMETER && !var->tunable && c->phase == CFMU_STEP_MODE)
            return fail(c, function, "parameter %s is fixed after initialization", var->name);
        if (!isfinite(in[k])) return fail(c, function, "%s = %g is not finite", var->name, in[k]);
        if (in[k] < var->min || in[k] > var->max)
            return fail(c, function, "%s = %.17g is outside [%.17g, %.17g]", var->name, in[k], var->min, var->max);
        if (var->above_min && !(in[k] > var->min))
            return fail(c, function, "%s must be > %.17g, got %.17g", var->name, var->min, in[k]);
    }
    for (size_t k = 0; k < nvr; k++) c->v[vr[k]] = in[k];
    if (nvr > 0) c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get((CfmuInstance *)component, "fmi2GetReal", vr, nvr, CFMU_REAL, value);
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return set((CfmuInstance *)component, "fmi2SetReal", vr, nvr, CFMU_REAL, value);
}

/* Integer and Boolean values travel as double inside (fmi2Integer and fmi2Boolean are both int):
 * a call's values go through one buffer (on the stack up to 32, else allocated), so a refused call
 * changes nothing, as for Reals. */
#define STACK_VALUES 32
static fmi2Status get_ints(fmi2Component component, const char *function, const fmi2ValueReference vr[],
                           size_t nvr, CfmuType type, int value[])
{
    CfmuInstance *c = (CfmuInstance *)component;
    double stack[STACK_VALUES], *buffer = nvr <= STACK_VALUES ? stack : malloc(nvr * sizeof *buffer);
    fmi2Status status;
    if (c == NULL) return fmi2Error;
    if (buffer == NULL) return fail(c, function, "out of memory");
    status = nvr > 0 && value == NULL ? fail(c, function, "null array") : get(c, function, vr, nvr, type, buffer);
    for (size_t k = 0; status == fmi2OK && k < nvr; k++)
        value[k] = type == CFMU_BOOLEAN ? (buffer[k] != 0.0 ? fmi2True : fmi2False) : (int)buffer[k];
    if (buffer != stack) free(buffer);
    return status;
}

static fmi2Status set_ints(fmi2Component component, const char *function, const fmi2ValueReference vr[],
                           size_t nvr, CfmuType type, const int value[])
{
    CfmuInstance *c = (CfmuInstance *)component;
    double stack[STACK_VALUES], *buffer = nvr <= STACK_VALUES ? stack : malloc(nvr * sizeof *buffer);
    fmi2Status status;
    if (c == NULL) return fmi2Error;
    if (buffer == NULL) return fail(c, function, "out of memory");
    if (nvr > 0 && value == NULL) {
        status = fail(c, function, "null array");
    } else {
        for (size_t k = 0; k < nvr; k++)
            buffer[k] = type == CFMU_BOOLEAN ? (value[k] ? 1.0 : 0.0) : (double)value[k];
        status = set(c, function, vr, nvr, type, buffer);
    }
    if (buffer != stack) free(buffer);
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_ints(c, "fmi2GetInteger", vr, nvr, CFMU_INTEGER, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_ints(c, "fmi2SetInteger", vr, nvr, CFMU_INTEGER, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_ints(c, "fmi2GetBoolean", vr, nvr, CFMU_BOOLEAN, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_ints(c, "fmi2SetBoolean", vr, nvr, CFMU_BOOLEAN, value);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)value;
    if (nvr == 0) return allowed((CfmuInstance *)component, "fmi2GetString", ~0u) ? fmi2OK : fmi2Error;
    return fail((CfmuInstance *)component, "fmi2GetString", "value reference %u: %s has no String variables",
                (unsigned)vr[0], CFMU_MODEL_IDENTIFIER);
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)value;
    if (nvr == 0) return allowed((CfmuInstance *)component, "fmi2SetString", ~0u) ? fmi2OK : fmi2Error;
    return fail((CfmuInstance *)component, "fmi2SetString", "value reference %u: %s has no String variables",
                (unsigned)vr[0], CFMU_MODEL_IDENTIFIER);
}

/* -- stepping -------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    CfmuInstance *c = (CfmuInstance *)component;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi2DoStep", IN(CFMU_STEP_MODE))) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) return fail(c, "fmi2DoStep", "communication step size must be > 0 s, got %g", h);
    if (!isfinite(t) || fabs(t - c->time) > 1e-9 * fmax(1.0, fabs(t)))
        return fail(c, "fmi2DoStep", "the step starts at t = %.17g s but the FMU is at t = %.17g s", t, c->time);
    c->dirty = 0; /* before the step: a model may set it to have its outputs computed at the next get */
    if (cfmu_model_step(c, t, h) != 0) {
        cfmu_error(c, "fmi2DoStep: the step from t = %.17g s over %g s failed (see the message before)", t, h);
        return fail_model(c);
    }
    c->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    return fail((CfmuInstance *)component, "fmi2CancelStep", "not supported: fmi2DoStep never returns fmi2Pending");
}

static fmi2Status no_status(fmi2Component component, const char *function)
{
    if (component == NULL) return fmi2Error;
    cfmu_error((CfmuInstance *)component, "%s: not supported: fmi2DoStep never returns fmi2Pending", function);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CfmuInstance *inst = (CfmuInstance *)c;
    if (inst != NULL && s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStringStatus");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((CfmuInstance *)c, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((CfmuInstance *)c, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((CfmuInstance *)c, "fmi2GetDirectionalDerivative", "not supported (providesDirectionalDerivative=false)");
}

/* -- FMU state: a byte copy of the instance's values and the model's plain-data state ----------------- */
typedef struct {
    unsigned magic;
    CfmuPhase phase;
    int dirty;
    double time;
    double v[CFMU_N_VARIABLES];
} Saved; /* followed by cfmu_model_size() bytes of the model */

#define SAVED_MAGIC 0xC1F3u
#define SAVED_SIZE (sizeof(Saved) + cfmu_model_size())

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    CfmuInstance *c = (CfmuInstance *)component;
    Saved *s;
    if (!allowed(c, "fmi2GetFMUstate", ~IN(CFMU_ERROR))) return fmi2Error;
    if (state == NULL) return fail(c, "fmi2GetFMUstate", "null state pointer");
    s = (Saved *)(*state != NULL ? *state : malloc(SAVED_SIZE));
    if (s == NULL) return fail(c, "fmi2GetFMUstate", "out of memory");
    s->magic = SAVED_MAGIC;
    s->phase = c->phase;
    s->dirty = c->dirty;
    s->time = c->time;
    memcpy(s->v, c->v, sizeof c->v);
    memcpy(s + 1, c->m, cfmu_model_size());
    *state = s;
    return fmi2OK;
}

static int valid(const Saved *s) { return s != NULL && s->magic == SAVED_MAGIC && s->phase <= CFMU_TERMINATED; }

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    CfmuInstance *c = (CfmuInstance *)component;
    const Saved *s = (const Saved *)state;
    if (!allowed(c, "fmi2SetFMUstate", ~0u)) return fmi2Error;
    if (!valid(s)) return fail(c, "fmi2SetFMUstate", "not an FMU state of %s", CFMU_MODEL_IDENTIFIER);
    c->phase = s->phase;
    c->dirty = s->dirty;
    c->time = s->time;
    memcpy(c->v, s->v, sizeof c->v);
    memcpy(c->m, s + 1, cfmu_model_size());
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    if (component == NULL) return fmi2Error;
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (c == NULL) return fmi2Error;
    if (!valid((const Saved *)state) || size == NULL)
        return fail(c, "fmi2SerializedFMUstateSize", "not an FMU state of %s", CFMU_MODEL_IDENTIFIER);
    *size = SAVED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    CfmuInstance *c = (CfmuInstance *)component;
    if (c == NULL) return fmi2Error;
    if (!valid((const Saved *)state) || bytes == NULL)
        return fail(c, "fmi2SerializeFMUstate", "not an FMU state of %s", CFMU_MODEL_IDENTIFIER);
    if (size != SAVED_SIZE)
        return fail(c, "fmi2SerializeFMUstate", "buffer of %zu bytes, the state has %zu", size, (size_t)SAVED_SIZE);
    memcpy(bytes, state, size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    CfmuInstance *c = (CfmuInstance *)component;
    void *copy;
    if (c == NULL) return fmi2Error;
    Saved head;
    if (bytes != NULL && size >= sizeof head) memcpy(&head, bytes, sizeof head);
    if (bytes == NULL || state == NULL || size != SAVED_SIZE || !valid(&head))
        return fail(c, "fmi2DeSerializeFMUstate", "%zu bytes are not a serialized state of %s", size,
                    CFMU_MODEL_IDENTIFIER);
    copy = *state != NULL ? *state : malloc(size);
    if (copy == NULL) return fail(c, "fmi2DeSerializeFMUstate", "out of memory");
    memcpy(copy, bytes, size);
    *state = copy;
    return fmi2OK;
}
