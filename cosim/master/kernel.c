/* The master's stepping loop in C (cosim/master/kernel.py builds the plan and loads this library).

   It runs what `Master.run` runs between two blocks, the same calls in the same order with the same
   arithmetic: for each base step, the step of the units due now (fmi2DoStep), the system inputs of
   the new time (sampled by Python into `input_values`), the exchange of the new time (Gauss-Seidel or
   Jacobi: fmi2SetReal/GetReal and the Integer/Boolean calls, feeds with their unit factor and offset,
   the finite check of every Real got) and the recorded row when one is due. No Python runs between
   steps: the FMUs' functions are called through their own pointers. It returns at the end of the
   block, when the rows are full, or at the first failure, which it describes in `KFailure` (Python
   raises the error the Python loop raises, with the same message). Compile with -ffp-contract=off:
   scale * value + offset is two roundings, as in Python.
*/
#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*SetReal)(void *, const unsigned *, size_t, const double *);
typedef int (*GetReal)(void *, const unsigned *, size_t, double *);
typedef int (*SetInt)(void *, const unsigned *, size_t, const int *);
typedef int (*GetInt)(void *, const unsigned *, size_t, int *);
typedef int (*DoStep)(void *, double, double, int);

enum { WARNING = 1, DISCARD = 2 };
/* KFailure.function */
enum { F_SET_REAL, F_GET_REAL, F_DO_STEP, F_SET_INTEGER, F_SET_BOOLEAN, F_GET_INTEGER, F_GET_BOOLEAN };
/* KFailure.kind */
enum { K_NONE, K_CALL, K_NON_FINITE, K_DISCARD };

typedef struct {        /* one Integer or Boolean call of a unit (TypedCalls' _sets/_gets) */
    void *function;     /* SetInt or GetInt */
    const unsigned *refs;
    size_t count;
    int *values;
    int32_t name;       /* F_SET_INTEGER ... F_GET_BOOLEAN */
    int32_t pad;
} KTyped;

typedef struct {        /* one unit (a Runtime) */
    void *component;
    SetReal set_real;
    GetReal get_real;
    DoStep do_step;
    const unsigned *in_refs;
    size_t n_in;
    double *in_values;
    const unsigned *out_refs;
    size_t n_out;
    double *out_values;
    KTyped *typed_sets;
    KTyped *typed_gets;
    int32_t n_typed_sets;
    int32_t n_typed_gets;
    int64_t step_ns;
    int64_t at_exchange;  /* progress codes */
    int64_t at_step;
    int32_t dirty;
    int32_t reread;
} KUnit;

typedef struct {        /* a Real feed of an entry: out_values[source] -> *target */
    double *target;
    int32_t target_unit;
    int32_t source;
    int32_t identity;   /* 1: copy; 0: scale * value + offset */
    int32_t pad;
    double scale;
    double offset;
} KFeed;

typedef struct {        /* an Integer/Boolean feed: *source -> *target */
    int *target;
    const int *source;
    int32_t target_unit;
    int32_t pad;
} KTypedFeed;

typedef struct {        /* a unit at a communication point of one phase, with its feeds */
    int32_t unit;
    int32_t feed_begin, feed_end;
    int32_t typed_feed_begin, typed_feed_end;
    int32_t pad;
} KEntry;

typedef struct {        /* a recorded value */
    const double *real;  /* or NULL: */
    const int *integer;
    double scale;
    double offset;
    int32_t identity;
    int32_t pad;
} KSlot;

typedef struct {        /* a system input's target */
    double *real;        /* or NULL: */
    int *integer;
    int32_t unit;
    int32_t pad;
} KInput;

typedef struct {
    KUnit *units;
    int32_t n_units;
    int32_t gauss_seidel;
    KEntry *entries;
    int32_t *phase_begin;  /* entries of phase p: [phase_begin[p], phase_begin[p + 1]) */
    int64_t period;        /* phases */
    KFeed *feeds;
    KTypedFeed *typed_feeds;
    KSlot *slots;
    int32_t n_slots;
    int32_t n_inputs;
    KInput *inputs;
    int64_t start_ns, base_ns, stop_ns;
    int64_t rec_start_ns, rec_interval_ns, rec_stop_ns;  /* TimeSeriesObserver's (no recording: interval 0) */
    int64_t *where;        /* the progress record's [code, time_ns] */
} KPlan;

typedef struct {
    int32_t kind;          /* K_NONE ... */
    int32_t unit;
    int32_t function;
    int32_t status;
    int64_t time_ns;
} KFailure;

typedef struct {           /* what changes while it runs */
    int64_t time_ns;
    int64_t steps;
    int64_t rows;          /* rows written into `rows` by this call */
    KFailure failure;
} KState;

static int fail(KState *state, int kind, int unit, int function, int status, int64_t t_ns) {
    state->failure.kind = kind;
    state->failure.unit = unit;
    state->failure.function = function;
    state->failure.status = status;
    state->failure.time_ns = t_ns;
    return -1;
}

static int all_finite(const KUnit *u) {
    for (size_t i = 0; i < u->n_out; i++)
        if (!isfinite(u->out_values[i])) return 0;
    return 1;
}

static int get_real(const KPlan *plan, KState *state, int k, int64_t t_ns) {
    KUnit *u = &plan->units[k];
    int status = u->get_real(u->component, u->out_refs, u->n_out, u->out_values);
    if (status > WARNING) return fail(state, K_CALL, k, F_GET_REAL, status, t_ns);
    return 0;
}

static int get_typed(const KPlan *plan, KState *state, int k, int64_t t_ns) {
    KUnit *u = &plan->units[k];
    for (int i = 0; i < u->n_typed_gets; i++) {
        KTyped *c = &u->typed_gets[i];
        int status = ((GetInt)c->function)(u->component, c->refs, c->count, c->values);
        if (status > WARNING) return fail(state, K_CALL, k, c->name, status, t_ns);
    }
    return 0;
}

static int set_inputs(const KPlan *plan, KState *state, int k, int64_t t_ns) {  /* Master._set */
    KUnit *u = &plan->units[k];
    if (u->n_in) {
        int status = u->set_real(u->component, u->in_refs, u->n_in, u->in_values);
        if (status > WARNING) return fail(state, K_CALL, k, F_SET_REAL, status, t_ns);
    }
    for (int i = 0; i < u->n_typed_sets; i++) {
        KTyped *c = &u->typed_sets[i];
        int status = ((SetInt)c->function)(u->component, c->refs, c->count, c->values);
        if (status > WARNING) return fail(state, K_CALL, k, c->name, status, t_ns);
    }
    u->dirty = 0;
    return 0;
}

/* Master.exchange at t_ns (the entries of its phase) */
static int exchange(const KPlan *plan, KState *state, int64_t t_ns) {
    int64_t phase = ((t_ns - plan->start_ns) / plan->base_ns) % plan->period;
    const KEntry *begin = plan->entries + plan->phase_begin[phase];
    const KEntry *end = plan->entries + plan->phase_begin[phase + 1];
    int64_t *where = plan->where;
    int gs = plan->gauss_seidel;
    where[1] = t_ns;
    if (!gs) {
        for (const KEntry *e = begin; e < end; e++) {
            KUnit *u = &plan->units[e->unit];
            where[0] = u->at_exchange;
            if (u->n_out && get_real(plan, state, e->unit, t_ns)) return -1;
            if (u->n_typed_gets && get_typed(plan, state, e->unit, t_ns)) return -1;
        }
    }
    for (const KEntry *e = begin; e < end; e++) {
        KUnit *u = &plan->units[e->unit];
        if (gs) {
            where[0] = u->at_exchange;
            if (u->dirty && set_inputs(plan, state, e->unit, t_ns)) return -1;
            if (u->n_out && get_real(plan, state, e->unit, t_ns)) return -1;
        }
        if (!all_finite(u)) return fail(state, K_NON_FINITE, e->unit, F_GET_REAL, 0, t_ns);
        const double *out = u->out_values;
        for (const KFeed *f = plan->feeds + e->feed_begin; f < plan->feeds + e->feed_end; f++) {
            *f->target = f->identity ? out[f->source] : f->scale * out[f->source] + f->offset;
            plan->units[f->target_unit].dirty = 1;
        }
        if (u->n_typed_gets) {
            if (gs && get_typed(plan, state, e->unit, t_ns)) return -1;
            for (const KTypedFeed *f = plan->typed_feeds + e->typed_feed_begin;
                 f < plan->typed_feeds + e->typed_feed_end; f++) {
                *f->target = *f->source;
                plan->units[f->target_unit].dirty = 1;
            }
        }
    }
    for (const KEntry *e = begin; e < end; e++) {
        KUnit *u = &plan->units[e->unit];
        if (u->dirty || !gs) {
            where[0] = u->at_exchange;
            if (set_inputs(plan, state, e->unit, t_ns)) return -1;
            if (u->reread) {
                if (u->n_out) {
                    if (get_real(plan, state, e->unit, t_ns)) return -1;
                    if (!all_finite(u)) return fail(state, K_NON_FINITE, e->unit, F_GET_REAL, 0, t_ns);
                }
                if (u->n_typed_gets && get_typed(plan, state, e->unit, t_ns)) return -1;
            }
        }
    }
    return 0;
}

/* Master.step at t_ns: the units of its phase step, the shorter last step included */
static int step(const KPlan *plan, KState *state, int64_t t_ns) {
    int64_t phase = ((t_ns - plan->start_ns) / plan->base_ns) % plan->period;
    const KEntry *begin = plan->entries + plan->phase_begin[phase];
    const KEntry *end = plan->entries + plan->phase_begin[phase + 1];
    double t = (double)t_ns / 1e9;
    int64_t remaining = plan->stop_ns - t_ns;
    for (const KEntry *e = begin; e < end; e++) {
        KUnit *u = &plan->units[e->unit];
        int64_t h_ns = u->step_ns <= remaining ? u->step_ns : remaining;
        plan->where[0] = u->at_step;
        int status = u->do_step(u->component, t, (double)h_ns / 1e9, 1);
        if (status > DISCARD) return fail(state, K_CALL, e->unit, F_DO_STEP, status, t_ns);
        if (status > WARNING) return fail(state, K_DISCARD, e->unit, F_DO_STEP, status, t_ns);
    }
    return 0;
}

/* Up to `steps` base steps from state->time_ns while it is before `last_ns`, the system inputs of
   step k at input_values[k * n_inputs ...] (reals) and input_integers[k * n_inputs ...] (integers),
   recorded rows into `rows` (1 + n_slots doubles each, at most `max_rows`). Returns 0, or -1 with
   state->failure set (the rows before it are in `rows`). */
int cosim_kernel_run(const KPlan *plan, KState *state, int64_t steps, int64_t last_ns,
                     const double *input_values, const int *input_integers, double *rows, int64_t max_rows) {
    int64_t width = 1 + plan->n_slots;
    state->rows = 0;
    state->failure.kind = K_NONE;
    for (int64_t k = 0; k < steps && state->time_ns < last_ns && state->rows < max_rows; k++) {
        int64_t t_ns = state->time_ns;
        if (step(plan, state, t_ns)) return -1;
        int64_t next = t_ns + plan->base_ns;
        t_ns = state->time_ns = next < plan->stop_ns ? next : plan->stop_ns;
        state->steps++;
        for (int i = 0; i < plan->n_inputs; i++) {  /* SystemInputs.step_commencing */
            const KInput *in = &plan->inputs[i];
            if (in->real) *in->real = input_values[k * plan->n_inputs + i];
            else *in->integer = input_integers[k * plan->n_inputs + i];
            plan->units[in->unit].dirty = 1;
        }
        if (exchange(plan, state, t_ns)) return -1;
        if (plan->rec_interval_ns > 0 &&  /* TimeSeriesObserver.step_complete */
            ((t_ns - plan->rec_start_ns) % plan->rec_interval_ns == 0 || t_ns == plan->rec_stop_ns)) {
            double *row = rows + state->rows * width;
            row[0] = (double)t_ns / 1e9;
            for (int i = 0; i < plan->n_slots; i++) {
                const KSlot *s = &plan->slots[i];
                double v = s->real ? *s->real : (double)*s->integer;
                row[1 + i] = s->identity ? v : s->scale * v + s->offset;
            }
            state->rows++;
        }
    }
    return 0;
}

/* the layout Python builds, checked at load: sizeof of each struct in this order */
int64_t cosim_kernel_layout(int i) {
    static const int64_t sizes[] = {sizeof(KTyped), sizeof(KUnit), sizeof(KFeed), sizeof(KTypedFeed),
                                    sizeof(KEntry), sizeof(KSlot), sizeof(KInput), sizeof(KPlan),
                                    sizeof(KFailure), sizeof(KState)};
    return i >= 0 && i < (int)(sizeof(sizes) / sizeof(sizes[0])) ? sizes[i] : -1;
}
