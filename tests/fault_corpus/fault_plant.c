/*
 * fault_plant.c: the clutch actuator plant (simplified) on the cfmu layer, with the interface of the
 * project's ClutchActuator (u, position, velocity, current; position_start, current_start), so it takes
 * the Plant's place in models/systems/clutch_loop.ssd as it is: no --map, and a sweep's or a run's
 * --fmus folder takes it as ClutchActuator.fmu. From fmi2DoStep at t >= fault_time on it misbehaves as
 * FAULT_KIND says (the builder defines FAULT_KIND before this text, one value per corpus FMU):
 *
 *     FAULT_NONE     behaves (the corpus' control)
 *     FAULT_EXIT0    exit(0) inside fmi2DoStep
 *     FAULT_EXIT3    exit(3) inside fmi2DoStep
 *     FAULT_ABORT    abort() (SIGABRT)
 *     FAULT_SEGV     a write through a null pointer the compiler cannot see (SIGSEGV)
 *     FAULT_HANG     an endless loop (sleeping in 10 ms slices: it hangs without taking a core)
 *     FAULT_NAN      the step succeeds but the output `current` is NaN from then on (with fault_time <= 0
 *                    already in initialization mode)
 *     FAULT_DISCARD  fmi2DoStep returns fmi2Discard (cfmu.c patched: a model step returning 2)
 *     FAULT_FATAL    fmi2DoStep returns fmi2Fatal (cfmu.c patched: a model step returning 3)
 *     FAULT_SLOW     the first slow_steps steps from fault_time on sleep slow_seconds each, then it
 *                    behaves
 *
 * Model (SI), tests/cfmu/actuator_mm.c's equations with the duty ratio u itself (clipped to [-1, 1]):
 *     x' = v,  v' = (KF i - K_SPRING max(x - X0, 0) - DAMPING v) / MASS,  i' = (VBAT u - KE v - RES i) / IND
 * integrated by RK4 in equal substeps of at most 0.1 ms.
 */

#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <time.h>

#include "cfmu.h"

#define FAULT_NONE 0
#define FAULT_EXIT0 1
#define FAULT_EXIT3 2
#define FAULT_ABORT 3
#define FAULT_SEGV 4
#define FAULT_HANG 5
#define FAULT_NAN 6
#define FAULT_DISCARD 7
#define FAULT_FATAL 8
#define FAULT_SLOW 9

#ifndef FAULT_KIND
#error "the builder defines FAULT_KIND"
#endif

/* what the patched cfmu.c fmi2DoStep makes of a model step's return value */
#define STEP_DISCARD 2
#define STEP_FATAL 3

#define KF 70.7          /* force constant, N/A */
#define KE 70.7          /* back-EMF constant, V.s/m */
#define MASS 124.4       /* equivalent mass, kg */
#define K_SPRING 50000.0 /* spring rate, N/m */
#define X0 0.002         /* free travel before the spring engages, m */
#define DAMPING 300.0    /* viscous damping, N.s/m */
#define RES 0.5          /* winding resistance, Ohm */
#define IND 2e-4         /* winding inductance, H */
#define VBAT 12.0        /* supply voltage, V */
#define DT_MAX 1e-4      /* largest RK4 substep, s */

struct CfmuModel {
    double s[3]; /* position [m], velocity [m/s], current [A] */
    long slow_done; /* slow steps slept so far */
};

CFMU_MODEL_SIZE

#if FAULT_KIND == FAULT_SEGV
static int *volatile nowhere = NULL; /* volatile: the compiler cannot prove the write below is to NULL */
#endif

static void outputs(CfmuInstance *c)
{
    c->v[VR_position] = c->m->s[0];
    c->v[VR_velocity] = c->m->s[1];
    c->v[VR_current] = c->m->s[2];
}

int cfmu_model_setup(CfmuInstance *c)
{
    c->m->s[0] = c->v[VR_position_start];
    c->m->s[1] = 0.0;
    c->m->s[2] = c->v[VR_current_start];
    c->m->slow_done = 0;
    outputs(c);
#if FAULT_KIND == FAULT_NAN
    if (c->v[VR_fault_time] <= 0.0) c->v[VR_current] = NAN; /* faulty from the start: NaN at initialization */
#endif
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c; /* no direct feedthrough */
    return 0;
}

static void derivatives(double u, const double s[3], double ds[3])
{
    const double compression = s[0] > X0 ? s[0] - X0 : 0.0;
    ds[0] = s[1];
    ds[1] = (KF * s[2] - K_SPRING * compression - DAMPING * s[1]) / MASS;
    ds[2] = (VBAT * u - KE * s[1] - RES * s[2]) / IND;
}

static void integrate(CfmuInstance *c, double h)
{
    double u = c->v[VR_u];
    const long n = (long)ceil(h / DT_MAX - 1e-9) > 0 ? (long)ceil(h / DT_MAX - 1e-9) : 1;
    const double dt = h / (double)n;
    double *s = c->m->s;
    if (u > 1.0) u = 1.0;
    if (u < -1.0) u = -1.0;
    for (long step = 0; step < n; step++) {
        double k1[3], k2[3], k3[3], k4[3], tmp[3];
        int j;
        derivatives(u, s, k1);
        for (j = 0; j < 3; j++) tmp[j] = s[j] + 0.5 * dt * k1[j];
        derivatives(u, tmp, k2);
        for (j = 0; j < 3; j++) tmp[j] = s[j] + 0.5 * dt * k2[j];
        derivatives(u, tmp, k3);
        for (j = 0; j < 3; j++) tmp[j] = s[j] + dt * k3[j];
        derivatives(u, tmp, k4);
        for (j = 0; j < 3; j++) s[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
}

#if FAULT_KIND == FAULT_HANG || FAULT_KIND == FAULT_SLOW
static void sleep_seconds(double seconds)
{
    struct timespec rest;
    rest.tv_sec = (time_t)seconds;
    rest.tv_nsec = (long)((seconds - (double)rest.tv_sec) * 1e9);
    while (nanosleep(&rest, &rest) != 0) {
    } /* resumed after a signal: sleep the rest */
}
#endif

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    const int faulty = t >= c->v[VR_fault_time] - 1e-9;
    if (faulty) {
#if FAULT_KIND == FAULT_EXIT0
        exit(0);
#elif FAULT_KIND == FAULT_EXIT3
        exit(3);
#elif FAULT_KIND == FAULT_ABORT
        abort();
#elif FAULT_KIND == FAULT_SEGV
        *nowhere = 1;
        raise(SIGSEGV); /* not reached */
#elif FAULT_KIND == FAULT_HANG
        for (;;) sleep_seconds(0.01);
#elif FAULT_KIND == FAULT_DISCARD
        cfmu_error(c, "fmi2DoStep: the step from t = %g s is discarded (fault corpus: Discard)", t);
        return STEP_DISCARD;
#elif FAULT_KIND == FAULT_FATAL
        cfmu_error(c, "fmi2DoStep: fatal error at t = %g s (fault corpus: Fatal)", t);
        return STEP_FATAL;
#elif FAULT_KIND == FAULT_SLOW
        if (c->m->slow_done < (long)c->v[VR_slow_steps]) {
            c->m->slow_done++;
            sleep_seconds(c->v[VR_slow_seconds]);
        }
#endif
    }
    integrate(c, h);
    outputs(c);
#if FAULT_KIND == FAULT_NAN
    if (faulty) c->v[VR_current] = NAN;
#endif
    return 0;
}
