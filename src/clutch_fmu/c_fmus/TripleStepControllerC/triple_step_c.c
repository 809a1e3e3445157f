/*
 * TripleStepControllerC: the triple-step controller of Gao et al. 2014 in C, the twin of the Python
 * TripleStepController FMU (clutch_fmu/control/triple_step.py behind python_fmus/controller_slave.py):
 * the same variables, SI units, causalities and start values (the interface is the Python one,
 * `triple_step_variables`), the same law and sampling rule.
 *
 * Design (one C function per block of the law, as the Python modules split it):
 *
 *   adc_quantize()      adc.py: q(x) = lo + lsb clamp(round_half_even((x - lo)/lsb), 0, 2^bits - 1)
 *   model_*()           model.py, eq. (7)-(10): B = b2 b3, A1 = da2/dx1 (35), A2 = da2/dx2 (38),
 *                       fs (10), the model acceleration x2' (5b) with Coulomb sign(x2)
 *   law_terms()         law.py, (31)-(33) (`full`) or (39)-(40) as printed: fs + ff + fP e1 + fI chi
 *                       + fD e1' (+ fDD e1''); coefficients (33)
 *   back_calculation()  law.py: chi <- chi + Ts (e1 + (sat(u) - u) / (fI Tt)), forward Euler
 *   shaping_update()    shaping.py, (34): exact-ZOH 2nd-order filter in error coordinates, flush < TINY
 *   setpoint_update()   setpoint.py: jumps through p^4/(s+p)^4 (exact ZOH, deviation coordinates),
 *                       the smooth part passed through with backward differences
 *   planner_update()    planner.py (issue 19 item 5; setpoint_planner): in place of setpoint_update, a jump
 *                       followed along the model's saturated trajectory at duty +-setpoint_duty_margin (RK4
 *                       at Ts/20), then a septic braking blend (setpoint_braking_time, x1.25 until within
 *                       the margin, else a warning); planner_follow() with setpoint_feedback: the switch
 *                       decided at every sample on the observer's state (drive at setpoint_drive_margin);
 *                       Python's operations in Python's order (bit for bit)
 *   observer_correct()  observer.py: x_hat = x_prior + K (z - C x_prior), z = (q(x1), q(x3))
 *   observer_predict()  observer.py: `substeps` explicit substeps of the nonlinear model, current
 *                       linearly implicit, stick/slip at zero speed, d a random walk
 *   battery_correct()   battery.py: an unmeasured battery's vbat from the current innovation of (5c), a
 *   battery_predict()   scalar Kalman filter (random walk, clamped); phi = d x3_prior / d vbat = u s with
 *                       s = d x3_prior / d(vbat u) from observer_predict; x3_prior moves by phi times the
 *                       estimate's change; R grows with the model's winding-voltage and inductance errors
 *   supply_correct()    supply.py (part "supply"): vbat AND the armature resistance R together when
 *   supply_predict()    resistance_estimated, a 2x2 Kalman filter on the same innovation, phi = (u s_V, s_R),
 *                       s_R = d x3_prior / d R from observer_predict; va() then adds (R_hat - R_m) x3
 *   observer_gain()     observer.py: K of the linear model at linearization_position, discretized by
 *                       expm (scaling and squaring, Taylor), from the discrete Riccati equation solved
 *                       by the Riccati recursion iterated to its fixed point (change <= 1e-15 of the
 *                       largest entry; 4x4, once at setup). The Python gain is scipy's
 *                       solve_discrete_are polished to the same fixed point (observer.riccati_fixed_point):
 *                       the two agree to ~1e-13 (tests/c_fmus/test_triple_step_c.py, through the
 *                       exported triple_step_c_observer_gain).
 *
 * State (struct CfmuModel, plain data so FMU state get/set is a byte copy): chi, the last unsaturated
 * u and speed, the observer state (x1, x2, x3, d) and the set-point generator (r_(k-1), w0..w3, S', S'')
 * or the planner (r_(k-1), S', S'', the running plan's data: a few numbers, no samples stored)
 * for the default variant, with the battery estimate (v, P, phi, R) when unmeasured; the two shaping
 * filters (y, y') for paper/full/filtered; the held duty, the sample grid's start time and the
 * sample_due flag; the derived data of setup (K, the filters' transition matrices, the model
 * constants, the spring contact point).
 *
 * Sampling (controller_slave.py): samples at t0 + k sample_time, u held in between (1 ms ZOH). A
 * communication step may not span a sample instant (fmi2Error, the Python message). A sample instant's
 * sample is taken, with the inputs as they are then, at the first fmi2GetReal in step mode or at the
 * next fmi2DoStep, whichever comes first, and inputs set after it at that instant do not count: the u
 * a master read is the u the controller applies (its observer predicts with it), in any calling
 * order (Jacobi reads before it sets). During initialization the outputs preview the first sample
 * on a copy of the state.
 *
 * Variants (`variant`): 0 default = full law on the observer's estimates with the set-point generator;
 * 1 paper = (39)-(40) on the shaping filter's outputs of reference and measured position, fs, A1, A2 at
 * (y, y', measured current); 2 full = (31)-(32) with the same filters; 3 filtered = paper with its own
 * gains (omega_n 900). A gain parameter at its start value (the default variant's) takes the selected
 * variant's value (VARIANT_GAINS, from controller.toml): the Python FMU does so for the gains a host
 * did not set, so the two differ only for a gain set explicitly to the default variant's value.
 *
 * Sensor noise (sensors.py): with sensor_noise on and an rms above 0, each sample (not a reset at rest)
 * adds sensor_position_noise n1 [m] and sensor_current_noise n2 [A] to the inputs before the ADC, n1
 * then n2 the next two draws of np.random.Generator(np.random.PCG64(noise_seed)).standard_normal,
 * reproduced bit for bit by numpy_normal.h (numpy's SeedSequence, PCG64 and ziggurat); the generator's
 * state is in the Controller struct, so FMU state get/set keeps it. A pending sample (outputs before
 * the step) draws on a copy, as the Python FMU's preview restores its snapshot.
 */
#include <math.h>
#include <string.h>

#include "cfmu.h"
#include "numpy_normal.h"
#include "spring_root.h"
#include "va_winding.h"

#define N_KNOTS VA_CURRENT_N
enum { DEFAULT = 0, PAPER = 1, FULL = 2, FILTERED = 3, N_VARIANTS = 4 };
enum { K0, K1, K2, K3, OMEGA_N, XI, TRACKING, N_GAINS }; /* GAIN_UNITS' order, as VARIANT_GAINS */

typedef struct { /* the controller's plant model (model.py), from the model_* parameters */
    double mass;              /* m_bar [kg] (6a) */
    double thrust;            /* (2 pi/h) Kt [N/A] */
    double emf;               /* (2 pi/h) Kv [V s/m] */
    double inductance;        /* La [H] */
    double c0, c1, c2, c3, x0; /* spring polynomial (Fig. 4), SI, contact point [m] */
    double coulomb;           /* Fc at zero load [N] (36), (6b) */
    double load_slope;        /* [N/m] (37) */
    double viscous;           /* [N s/m] (38) */
    double va_voltage[N_KNOTS], va_slope[N_KNOTS]; /* va(x3) at model_armature_resistance (va_winding.h) */
    int shifted;              /* supply: va at the estimated resistance, va(x3) + shift x3 */
    double shift;             /* supply: R_hat - model_armature_resistance [Ohm] */
} Model;

typedef struct { double a00, a01, a10, a11, y, v; } Shaping; /* (34): transition, state (y [m], y' [m/s]) */

typedef struct {
    double ad[16];                  /* p^4/(s+p)^4 transition, row major */
    double threshold;               /* jump threshold [m per sample] */
    double r, w[4], s1, s2;         /* r_(k-1) [m], deviation w = z - J, S', S'' */
} Setpoint;

/* the set-point planner (planner.py, issue 19 item 5; plannerc's part): one plan, plain data. Its
 * samples are computed when they are due, not stored: those of the saturated phase from the RK4
 * state `y`, replayed from the start with the same steps as at planning (the same bits), those of
 * the braking blend from the septic's coefficients. No buffer, so the FMU state stays a byte copy. */
typedef struct {
    long samples;             /* the plan's number of samples (0: no plan) */
    double target, um, tb;    /* r1 [m], the saturated duty s m [1], the braking time T_b [s] */
    double t_switch;          /* t_s = n_s h [s] */
    double voltage, gain;     /* vbat [V] at the jump, B [m/s^3] of the law there */
    double shift;             /* the model's va shift [Ohm] at the jump (supply: R_hat - R_m; else 0) */
    double begin[4], c[4];    /* septic_blend: (x1, x2, x2', x2'') at t_s [m, m/s^n], c4..c7 */
    double y[3];              /* the saturated phase's RK4 state [m, m/s, A] at substep `index` */
    long index;
} Plan;

typedef struct { /* planner.TrajectoryPlanner: the state of `update` and `follow`, its parameters */
    int on;                   /* setpoint_planner, default variant: jumps planned, not shaped */
    int feedback;             /* setpoint_feedback (with on): the switch decided on the observer's state */
    double margin, braking;   /* setpoint_duty_margin m [1], setpoint_braking_time T_b [s] */
    double drive;             /* drive_margin [1] of phase 1: setpoint_drive_margin with feedback, else m */
    double veps;              /* v_eps [m/s] of the model's regularized friction (plant.friction) */
    double ts, h, threshold;  /* Ts, the RK4 step Ts / PLANNER_SUBSTEPS [s], jump threshold [m] */
    double voltage;           /* vbat [V] the controller uses at this sample (set before update) */
    double r, s1, s2;         /* r_(k-1) [m], S'_(k-1), S''_(k-1) of the smooth part */
    long k;                   /* the running plan's sample due */
    double planned_braking;   /* planned_braking_time [s]: the T_b the last plan_from chose */
    int following;            /* follow's phase 1 runs towards `target` (its _target is not None) */
    double target, follow_braking; /* follow's r1 [m] and the T_b [s] it switches on (_braking) */
    Plan plan;
} Planner;

typedef struct { /* the measurement chain (adc.py) */
    double low[2], lsb[2], top[2]; /* position [m], current [A] */
    int enabled;
} Adc;

typedef struct { /* the sensors' noise before the ADC (sensors.py) */
    int enabled;                   /* sensor_noise on and an rms > 0 */
    double rms[2];                 /* position [m], current [A] */
    NumpyPcg64 rng;                /* numpy's PCG64(noise_seed), as it stands */
} Noise;

typedef struct { /* battery.py: vbat when nobody measures it, a scalar Kalman filter on (5c) */
    int measured;             /* battery_measured: the input is read */
    int estimating;           /* unmeasured and the default variant: the estimate is used */
    double nominal;           /* model_battery_voltage [V]: the prior (and the unmeasured others' vbat) */
    double p0, q, r0;         /* prior variance [V^2], drift per sample [V^2], innovation noise [A^2] */
    double le, ve;            /* inductance_error [1], winding_error [V]: the model's errors in R */
    double low, high;         /* clamp of the estimate [V] */
    double v, p, phi, r;      /* estimate [V], its variance [V^2], d x3_prior / d vbat [A/V], R [A^2] */
} Battery;

typedef struct { /* supply.py (part "supply"): (vbat, R) together, a 2x2 Kalman filter on (5c) */
    int estimating;           /* resistance_estimated and the default variant */
    double r_model;           /* model_armature_resistance [Ohm]: the prior of R */
    double p0v, p0r, qv, qr;  /* prior variances [V^2], [Ohm^2], drifts per sample [V^2], [Ohm^2] */
    double n0, le, ve, ee;    /* R0 [A^2], inductance_error [1], winding_error [V], emf_error (2 pi/h) Kv [V s/m] */
    double ce;                /* correction_error (2 pi/h) Kv [V s/m] */
    double vlow, vhigh, rlow, rhigh; /* clamps [V], [Ohm] */
    double v, r, pvv, pvr, prr, fv, fr, n; /* estimates, P, phi = (d x3/d vbat, d x3/d R), R [A^2] */
} Supply;

typedef struct { /* everything that determines the next samples, plus setup's derived data */
    Model model;
    Adc adc;
    Noise noise;
    int variant, full, substeps;
    double gains[N_GAINS];
    double ts;                /* sample time [s] */
    double k[4][2];           /* observer gain */
    double x[4];              /* observer state x1 [m], x2 [m/s], x3 [A], d [N] */
    Setpoint setpoint;
    Planner planner;          /* the set-point planner (planner.py), in place of `setpoint` when on */
    Shaping reference_filter, position_filter;
    double integral;          /* chi [m s] */
    double unsaturated;       /* u before saturation [1] */
    double speed;             /* x2 the law used at the last sample [m/s] */
    double duty;              /* the duty held since the last sample [1] */
    double vbat;              /* battery voltage the law used at the last sample [V] */
    Battery battery;          /* the online estimate of vbat (battery.py), unmeasured default only */
    Supply supply;            /* supply: (vbat, R) estimated together (supply.py) */
    double resistance;        /* supply: armature resistance the model used at the last sample [Ohm] */
} Controller;

struct CfmuModel {
    Controller ctl;
    double start_time; /* t0 of the sample grid [s] */
    int sample_due;    /* the current time is a sample instant whose sample is not committed yet */
};
CFMU_MODEL_SIZE

/* -- the measurement chain (adc.py) ------------------------------------------------------------ */
static double adc_quantize(const Adc *a, int channel, double x)
{
    double count;
    if (!a->enabled) return x;
    count = nearbyint((x - a->low[channel]) / a->lsb[channel]); /* half to even, as Python's round */
    return a->low[channel] + a->lsb[channel] * (count < 0.0 ? 0.0 : count > a->top[channel] ? a->top[channel] : count);
}

/* Sensors.measure: the noise (two draws per sample, position first), then the ADC; z = (z1 [m], z2 [A]) */
static void measure(Controller *c, double position, double current, double z[2])
{
    if (c->noise.enabled) {
        position += numpy_standard_normal(&c->noise.rng, NULL) * c->noise.rms[0];
        current += numpy_standard_normal(&c->noise.rng, NULL) * c->noise.rms[1];
    }
    z[0] = adc_quantize(&c->adc, 0, position);
    z[1] = adc_quantize(&c->adc, 1, current);
}

/* -- the controller's plant model (model.py, eq. 7-10) ---------------------------------------- */
/* va(i) [V] and dva/di [V/A] of the model's table: cubic Hermite between the knots, linear outside
 * (voltage_map.py) */
static double va_table(const Model *m, double i, double *dva)
{
    const double *x = VA_CURRENT, *v = m->va_voltage, *s = m->va_slope;
    int lo = 0, hi = N_KNOTS, k;
    double h, t, m0, m1, c2, c3;
    while (lo < hi) { /* k = bisect_right(x, i) - 1 */
        int mid = (lo + hi) / 2;
        if (i < x[mid]) hi = mid; else lo = mid + 1;
    }
    k = lo - 1;
    if (k < 0) { *dva = s[0]; return v[0] + s[0] * (i - x[0]); }
    if (k >= N_KNOTS - 1) { *dva = s[N_KNOTS - 1]; return v[N_KNOTS - 1] + s[N_KNOTS - 1] * (i - x[N_KNOTS - 1]); }
    h = x[k + 1] - x[k];
    m0 = s[k] * h;
    m1 = s[k + 1] * h;
    c2 = 3.0 * (v[k + 1] - v[k]) - 2.0 * m0 - m1;
    c3 = 2.0 * (v[k] - v[k + 1]) + m0 + m1;
    t = (i - x[k]) / h;
    *dva = (m0 + t * (2.0 * c2 + t * (3.0 * c3))) / h;
    return v[k] + t * (m0 + t * (c2 + t * c3));
}

/* va(i) [V] and dva/di [V/A] the controller uses: the table's, at the estimated resistance when the
 * resistance is estimated (part "supply", model.WindingEstimate: + shift i, + shift) */
static double va(const Model *m, double i, double *dva)
{
    double v = va_table(m, i, dva);
    if (m->shifted) {
        v = v + m->shift * i;
        *dva = *dva + m->shift;
    }
    return v;
}

static double spring_force(const Model *m, double x) /* Fs(x1) [N] (Fig. 4) */
{
    return x < m->x0 ? 0.0 : ((m->c3 * x + m->c2) * x + m->c1) * x + m->c0;
}

static double spring_stiffness(const Model *m, double x) /* dFs/dx1 [N/m] (35) */
{
    return x < m->x0 ? 0.0 : (3.0 * m->c3 * x + 2.0 * m->c2) * x + m->c1;
}

static double friction_level(const Model *m, double x1) /* Fc(x1) [N] (36)-(37) */
{
    return x1 > m->x0 ? m->coulomb + m->load_slope * (x1 - m->x0) : m->coulomb;
}

static double model_gain(const Model *m, double vbat) /* B = b2 b3 [m/s^3] (8) */
{
    return m->thrust / m->mass * vbat / m->inductance;
}

static double model_a1(const Model *m, double x1, double x2) /* A1 = da2/dx1 [1/s^2] (35), (37) */
{
    const double dff = x1 > m->x0 ? m->load_slope * (x2 >= 0.0 ? 1.0 : -1.0) : 0.0;
    return -(spring_stiffness(m, x1) + dff) / m->mass;
}

static double model_a2(const Model *m) { return -m->viscous / m->mass; } /* A2 = da2/dx2 [1/s] (38) */

static double model_steady(const Model *m, double x2, double x3, double vbat) /* fs [1] (10) */
{
    double dva;
    const double a3 = -m->emf / m->inductance;
    return (-a3 * x2 * m->inductance + va(m, x3, &dva)) / vbat;
}

static double model_acceleration(const Model *m, double x1, double x2, double x3, double d) /* x2' (5b) */
{
    const double ff = x2 > 0.0 ? friction_level(m, x1) + m->viscous * x2
                    : x2 < 0.0 ? -friction_level(m, x1) + m->viscous * x2 : 0.0;
    return (m->thrust * x3 - spring_force(m, x1) - ff - d) / m->mass;
}

/* -- the law (law.py, eq. 31-33, 39-40) ------------------------------------------------------- */
/* u [1] before saturation from the state x (x1, x2, x3), reference (y*, y*', y*'', y*'''), errors
 * (e1, e1', e1''), chi [m s] and vbat [V]: fs + ff + fP e1 + fI chi + fD e1' + fDD e1'' (31)-(32) */
static double law_terms(const Controller *c, const double x[3], const double ref[4], const double e[3],
                        double chi, double vbat)
{
    const Model *m = &c->model;
    const double *g = c->gains;
    const double a1 = model_a1(m, x[0], x[1]), a2 = model_a2(m), b = model_gain(m, vbat);
    const double fp = -(g[K0] + g[K1] * g[K3]) / b, fi = -g[K0] * g[K3] / b;          /* (33) */
    const double fd = -(g[K1] - a1 + g[K2] * g[K3]) / b, fdd = -(g[K2] - a2 - g[K3]) / b;
    double ff = (-a1 * ref[1] - a2 * ref[2]) / b;                                     /* (39) */
    if (c->full) ff += ref[3] / b;                                                    /* (14) */
    return model_steady(m, x[1], x[2], vbat) + ff + fp * e[0] + fi * chi + fd * e[1]
           + (c->full ? fdd * e[2] : 0.0);
}

/* anti-windup: chi' = e1 + (sat(u) - u) / (fI Tt), forward Euler */
static double back_calculation(const Controller *c, double error, double u, double applied, double vbat)
{
    const double fi = -c->gains[K0] * c->gains[K3] / model_gain(&c->model, vbat);
    return c->integral + c->ts * (error + (applied - u) / (fi * c->gains[TRACKING]));
}

/* -- the filters (shaping.py (34), setpoint.py) ---------------------------------------------- */
static void shaping_update(Shaping *f, double wn, double xi, double r, double out[4])
{
    const double w2 = wn * wn, c1 = 2.0 * xi * wn, y = f->y, v = f->v, e = y - r;
    const double acc = -w2 * e - c1 * v, jerk = -w2 * v - c1 * acc;   /* (34), r_k applied and held */
    double e_next = f->a00 * e + f->a01 * v, v_next = f->a10 * e + f->a11 * v;
    if (-TINY < e_next && e_next < TINY && -TINY < v_next && v_next < TINY) e_next = v_next = 0.0;
    f->y = r + e_next;
    f->v = v_next;
    out[0] = y; out[1] = v; out[2] = acc; out[3] = jerk;
}

static void setpoint_update(Setpoint *s, double ts, double r, double out[4])
{
    const double d = r - s->r;
    double w0 = s->w[0], w1 = s->w[1], w2 = s->w[2], w3 = s->w[3], s1, s2, s3;
    s->r = r;
    if (d > s->threshold || d < -s->threshold) {
        w0 -= d; /* jump: J += d */
        s1 = 0.0;
    } else {
        s1 = d / ts; /* smooth: S += d, backward difference */
    }
    s2 = (s1 - s->s1) / ts;
    s3 = (s2 - s->s2) / ts;
    s->s1 = s1;
    s->s2 = s2;
    if (w0 != 0.0 || w1 != 0.0 || w2 != 0.0 || w3 != 0.0) {
        const double *a = s->ad;
        double n[4];
        for (int i = 0; i < 4; i++) n[i] = a[4 * i] * w0 + a[4 * i + 1] * w1 + a[4 * i + 2] * w2 + a[4 * i + 3] * w3;
        if (-TINY < n[0] && n[0] < TINY && -TINY < n[3] && n[3] < TINY && -TINY < n[1] && n[1] < TINY
            && -TINY < n[2] && n[2] < TINY)
            n[0] = n[1] = n[2] = n[3] = 0.0;
        memcpy(s->w, n, sizeof n);
    }
    out[0] = r + w0; out[1] = w1 + s1; out[2] = w2 + s2; out[3] = w3 + s3;
}

/* -- the set-point planner (planner.py, issue 19 item 5; plannerc's part) ------------------------ *
 * TrajectoryPlanner's arithmetic, operation for operation in Python's order (a*b/c is (a*b)/c), so
 * that the reference it gives is Python's bit for bit (tests/c_fmus/test_triple_step_c_planner.py):
 * x ** n is libm pow (CPython's float_pow), sum() a plain left-to-right sum (CPython 3.11; 3.12's
 * sum is compensated), max/min keep the first of equals. */

/* x ** n of Python floats: pow(x, n), the exponent hidden from the compiler (GCC would rewrite
 * pow(x, 2.0) as x * x, which can differ from pow in the last bit) */
static double py_pow(double x, int n)
{
    volatile double e = n;
    return pow(x, e);
}

static double friction_exact(const Model *m, double x1, double x2) /* plant.friction exact: Ff [N] */
{
    if (x2 > 0.0) return friction_level(m, x1) + m->viscous * x2;
    if (x2 < 0.0) return -friction_level(m, x1) + m->viscous * x2;
    return 0.0;
}

/* rhs: (x1', x2', x3') at duty u, drive u vbat, no load (5)-(6), the saturated stick damper */
static void plan_rhs(const Planner *p, const Model *m, double voltage, const double y[3], double u, double f[3])
{
    double dva;
    const double net = m->thrust * y[2] - spring_force(m, y[0]);
    const double level = friction_level(m, y[0]);
    const double s = net + level / p->veps * y[1];
    const double ff = (s > level ? level : s < -level ? -level : s) + m->viscous * y[1];
    f[0] = y[1];
    f[1] = (net - ff) / m->mass;
    f[2] = (u * voltage - m->emf * y[1] - va(m, y[2], &dva)) / m->inductance;
}

/* rk4: one classical Runge-Kutta step of plan_rhs over h [s] at duty u (out may be y) */
static void plan_rk4(const Planner *p, const Model *m, double voltage, const double y[3], double u, double h,
                     double out[3])
{
    double k1[3], k2[3], k3[3], k4[3], z[3];
    plan_rhs(p, m, voltage, y, u, k1);
    for (int i = 0; i < 3; i++) z[i] = y[i] + 0.5 * h * k1[i];
    plan_rhs(p, m, voltage, z, u, k2);
    for (int i = 0; i < 3; i++) z[i] = y[i] + 0.5 * h * k2[i];
    plan_rhs(p, m, voltage, z, u, k3);
    for (int i = 0; i < 3; i++) z[i] = y[i] + h * k3[i];
    plan_rhs(p, m, voltage, z, u, k4);
    for (int i = 0; i < 3; i++) out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* jerk: x2' [m/s^2] (a) and x2'' = b2 x3' + A1 x2 + A2 x2' [m/s^3] (j) at y and duty u */
static void plan_jerk(const Planner *p, const Model *m, double voltage, const double y[3], double u, double *a,
                      double *j)
{
    double f[3];
    plan_rhs(p, m, voltage, y, u, f);
    *a = f[1];
    *j = m->thrust * f[2] / m->mass + model_a1(m, y[0], y[1]) * y[1] + model_a2(m) * f[1];
}

/* duty_for: u [1] for which the model at y has x2' = a and x2'' = j (the inverse of plan_jerk) */
static double plan_duty_for(const Model *m, double voltage, const double y[3], double a, double j)
{
    double dva;
    const double di = m->mass * (j - model_a1(m, y[0], y[1]) * y[1] - model_a2(m) * a) / m->thrust;
    return (m->inductance * di + m->emf * y[1] + va(m, y[2], &dva)) / voltage;
}

/* current_for: x3 [A] whose thrust gives the acceleration a at (x1, x2) (Coulomb friction sliding) */
static double plan_current_for(const Model *m, double x1, double x2, double a)
{
    return (m->mass * a + spring_force(m, x1) + friction_exact(m, x1, x2)) / m->thrust;
}

/* blend_distance: v T/2 + a T^2/12 + j T^3/120 [m], the distance the braking blend covers from y */
static double plan_blend_distance(const Planner *p, const Model *m, double voltage, const double y[3], double u,
                                  double tb)
{
    double a, j;
    plan_jerk(p, m, voltage, y, u, &a, &j);
    return 0.5 * tb * y[1] + tb * tb / 12.0 * a + py_pow(tb, 3) / 120.0 * j;
}

/* septic_blend: c4..c7 of the 7th-degree polynomial from begin = (x, v, a, j) at 0 to rest on target
 * at T (PLANNER_SEPTIC: the inverse of its end conditions, rows c4..c7) */
static void septic_coefficients(const double begin[4], double target, double t, double c[4])
{
    const double x = begin[0], v = begin[1], a = begin[2], j = begin[3];
    const double e[4] = {target - (x + v * t + a * t * t / 2.0 + j * py_pow(t, 3) / 6.0),
                         -(v + a * t + j * t * t / 2.0) * t, -(a + j * t) * t * t, -j * py_pow(t, 3)};
    for (int n = 0; n < 4; n++) {
        double sum = 0.0;
        for (int i = 0; i < 4; i++) sum += PLANNER_SEPTIC[4 * n + i] * e[i];
        c[n] = sum / py_pow(t, n + 4);
    }
}

/* the blend at tau [s] after t_s: (p, p', p'', p''') [m, m/s^n] */
static void septic_at(const double begin[4], const double c[4], double tau, double out[4])
{
    const double x = begin[0], v = begin[1], a = begin[2], j = begin[3];
    double p = x + v * tau + a * tau * tau / 2.0 + j * py_pow(tau, 3) / 6.0;
    double d1 = v + a * tau + j * tau * tau / 2.0, d2 = a + j * tau, d3 = j;
    for (int n = 0; n < 4; n++) {
        const int k = n + 4;
        p += c[n] * py_pow(tau, k);
        d1 += k * c[n] * py_pow(tau, k - 1);
        d2 += k * (k - 1) * c[n] * py_pow(tau, k - 2);
        d3 += k * (k - 1) * (k - 2) * c[n] * py_pow(tau, k - 3);
    }
    out[0] = p; out[1] = d1; out[2] = d2; out[3] = d3;
}

/* the plan's duty at t [s] after the jump: +-m, then what the blend needs */
static double plan_duty(const Model *m, const Plan *q, double t)
{
    double b[4], y[3], tau;
    if (t < q->t_switch) return q->um;
    tau = t - q->t_switch;
    septic_at(q->begin, q->c, q->tb < tau ? q->tb : tau, b);
    y[0] = b[0]; y[1] = b[1]; y[2] = plan_current_for(m, b[0], b[1], b[2]);
    return plan_duty_for(m, q->voltage, y, b[2], b[3]);
}

/* ZOH: the plan's mean duty over [t, t + Ts] (PLANNER_ZOH_POINTS midpoints) */
static double plan_mean(const Planner *p, const Model *m, const Plan *q, double t)
{
    const int points = (int)PLANNER_ZOH_POINTS;
    double sum = 0.0;
    for (int i = 0; i < points; i++) sum += plan_duty(m, q, t + (i + 0.5) * p->ts / PLANNER_ZOH_POINTS);
    return sum / PLANNER_ZOH_POINTS;
}

/* the phase of sample k: 1 saturated, 2 braking, 0 after the plan (t = k Ts) */
static int plan_phase(const Planner *p, const Plan *q, long k, double *t)
{
    *t = k * p->ts;
    if (*t < q->t_switch - 1e-12) return 1;
    if (*t - q->t_switch < q->tb - 1e-12) return 2;
    return 0;
}

/* _plan_with: the plan from start to rest on target with the braking time tb [s] into q, and the
 * largest mean duty it asks of the law against the motion (-s u, braking) and along it (s u, driving).
 * Returns 0, or 1 if the model does not reach the switch within PLANNER_MAX_TIME (q->samples 0). */
static int plan_with(const Planner *p, const Model *m, const double start[3], double target, double tb, Plan *q,
                     double *braking, double *driving)
{
    const double s = target > start[0] ? 1.0 : -1.0, um = s * p->drive, h = p->h, voltage = p->voltage;
    double y[3] = {start[0], start[1], start[2]}, a, j, t;
    long states = 1, k = 0;
    memset(q, 0, sizeof *q);
    while (s * (target - y[0]) > s * plan_blend_distance(p, m, voltage, y, um, tb)) {
        if (states * h > PLANNER_MAX_TIME) return 1;
        plan_rk4(p, m, voltage, y, um, h, y);
        states++;
    }
    plan_jerk(p, m, voltage, y, um, &a, &j);
    q->target = target;
    q->um = um;
    q->tb = tb;
    q->t_switch = (states - 1) * h;
    q->voltage = voltage;
    q->shift = m->shift;
    q->gain = model_gain(m, voltage);
    q->begin[0] = y[0]; q->begin[1] = y[1]; q->begin[2] = a; q->begin[3] = j;
    septic_coefficients(q->begin, target, tb, q->c);
    memcpy(q->y, start, sizeof q->y);
    q->index = 0;
    *braking = *driving = 0.0;
    while (plan_phase(p, q, k, &t)) {
        const double mean = plan_mean(p, m, q, t);
        if (-s * mean > *braking) *braking = -s * mean;
        if (s * mean > *driving) *driving = s * mean;
        k++;
    }
    q->samples = k;
    return 0;
}

/* _within: the plan's duty within its bounds, against the motion duty_margin, along it drive_margin */
static int plan_within(const Planner *p, double braking, double driving)
{
    return braking <= p->margin + 1e-9 && driving <= p->drive + 1e-9;
}

/* plan_with and the error of a target out of reach (t [s]: the sample's time, for the message) */
static int plan_reached(CfmuInstance *inst, const Planner *p, const Model *m, const double start[3], double target,
                        double tb, double t, Plan *q, double *braking, double *driving)
{
    if (!plan_with(p, m, start, target, tb, q, braking, driving)) return 0;
    cfmu_error(inst, "%s: set-point planner at t = %.9g s: the model does not reach %g m within %g s at duty %g "
               "of %g V", inst->name, t, target, PLANNER_MAX_TIME, p->margin, p->voltage);
    return 1;
}

/* plan: the plan from start (x1 [m], x2 [m/s], x3 [A]) to rest on target [m] into q, the first braking
 * time T_b g^n within the bounds (else the last, with a warning; planned_braking: the T_b chosen);
 * none if at rest there (within 1e-12 m). Returns 0, or 1 after cfmu_error (t [s]: the sample's time). */
static int plan_from(CfmuInstance *inst, Planner *p, const Model *m, const double start[3], double target,
                     double t, Plan *q)
{
    double tb = p->braking, braking = 0.0, driving = 0.0;
    memset(q, 0, sizeof *q);
    if (fabs(target - start[0]) <= 1e-12 && start[1] == 0.0) return 0;
    for (int n = 0; n < (int)PLANNER_BLEND_TRIES; n++) {
        if (plan_reached(inst, p, m, start, target, tb, t, q, &braking, &driving)) return 1;
        p->planned_braking = tb;
        if (plan_within(p, braking, driving)) return 0;
        tb *= PLANNER_BLEND_GROWTH;
    }
    cfmu_warning(inst, "%s: set-point planner at t = %.9g s: braking to %g m needs duty %.3g > margin %g even "
                 "over %.3g s", inst->name, t, target, driving > braking ? driving : braking, p->margin,
                 tb / PLANNER_BLEND_GROWTH);
    return 0;
}

/* plan_braking: plan_with at the braking time tb [s] `follow` switched on, a warning when the braking
 * needs more than the bounds (the feedback takes the rest). Returns 0, or 1 after cfmu_error. */
static int plan_braking(CfmuInstance *inst, const Planner *p, const Model *m, const double start[3], double target,
                        double tb, double t, Plan *q)
{
    double braking, driving;
    if (plan_reached(inst, p, m, start, target, tb, t, q, &braking, &driving)) return 1;
    if (!plan_within(p, braking, driving))
        cfmu_warning(inst, "%s: set-point planner at t = %.9g s: braking to %g m needs duty %.3g > margin %g over "
                     "%.3g s", inst->name, t, target, driving > braking ? driving : braking, p->margin, tb);
    return 0;
}

/* the plan's sample k (< samples): (x1 - target, x2, x2', x2'' + ZOH correction, x3), on the model as
 * it was at the jump (Python computes every sample then: va's shift may have moved since) */
static void plan_row(const Planner *p, const Model *model, Plan *q, long k, double row[5])
{
    Model frozen = *model;
    const Model *m = &frozen;
    double t, y[3], a, j, b[4];
    frozen.shift = q->shift;
    if (plan_phase(p, q, k, &t) == 1) {
        const long index = (long)nearbyint(t / p->h); /* states[int(round(t / h))] */
        while (q->index < index) { /* the same RK4 steps as at planning */
            plan_rk4(p, m, q->voltage, q->y, q->um, p->h, q->y);
            q->index++;
        }
        memcpy(y, q->y, sizeof y);
        plan_jerk(p, m, q->voltage, y, q->um, &a, &j);
    } else {
        septic_at(q->begin, q->c, t - q->t_switch, b);
        y[0] = b[0]; y[1] = b[1]; y[2] = plan_current_for(m, b[0], b[1], b[2]);
        a = b[2];
        j = b[3];
    }
    row[0] = y[0] - q->target;
    row[1] = y[1];
    row[2] = a;
    row[3] = j + q->gain * (plan_mean(p, m, q, t) - plan_duty(m, q, t));
    row[4] = y[2];
}

/* update: the sample r [m] at time t [s] -> (y*, y*', y*'', y*''') (TrajectoryPlanner.update: a jump is
 * planned from the plan's state at this sample, or from rest; the smooth part passes through with
 * backward differences). Returns 0, or 1 after cfmu_error. */
static int planner_update(CfmuInstance *inst, Planner *p, const Model *m, double r, double t, double out[4])
{
    const double ts = p->ts, d = r - p->r, r_prev = p->r;
    double w[5] = {0.0, 0.0, 0.0, 0.0, 0.0}, s1, s2, s3;
    p->r = r;
    if (d > p->threshold || d < -p->threshold) {
        double start[3];
        const int running = p->plan.samples > 0;
        if (running) plan_row(p, m, &p->plan, p->k, w);
        start[0] = r_prev + w[0];
        start[1] = w[1];
        start[2] = running ? w[4] : spring_force(m, start[0]) / m->thrust;
        if (plan_from(inst, p, m, start, r, t, &p->plan)) return 1;
        p->k = 0;
        s1 = 0.0;
    } else {
        s1 = d / ts;
    }
    s2 = (s1 - p->s1) / ts;
    s3 = (s2 - p->s2) / ts;
    p->s1 = s1;
    p->s2 = s2;
    w[0] = w[1] = w[2] = w[3] = 0.0;
    if (p->plan.samples > 0) {
        plan_row(p, m, &p->plan, p->k, w);
        if (++p->k >= p->plan.samples) {
            p->plan.samples = 0;
            p->k = 0;
        }
    }
    out[0] = r + w[0]; out[1] = w[1] + s1; out[2] = w[2] + s2; out[3] = w[3] + s3;
    return 0;
}

/* follow: `update` with the switch decided in feedback on the observer's state (x1 [m], x2 [m/s],
 * x3 [A]) and the model as it is at this sample (its voltage): after a jump, phase 1 gives the state
 * itself driven at +-drive_margin (x1, x2, the model's acceleration, the jerk at that duty) while one
 * sample's look-ahead (PLANNER_SUBSTEPS RK4 steps) does not reach the switch; then the braking is
 * planned from the state at the T_b of the open-loop plan at the jump and tracked as `update` tracks
 * a plan. Returns 0, or 1 after cfmu_error. */
static int planner_follow(CfmuInstance *inst, Planner *p, const Model *m, double r, const double state[3],
                          double t, double out[4])
{
    const double d = r - p->r;
    double um, sign, z[3], a, j;
    if (d > p->threshold || d < -p->threshold) {
        Plan discarded; /* the open-loop plan from here: for the braking time this jump needs */
        p->r = r;
        p->s1 = p->s2 = 0.0;
        p->plan.samples = 0;
        p->k = 0;
        p->following = 1;
        p->target = r;
        if (plan_from(inst, p, m, state, r, t, &discarded)) return 1;
        p->follow_braking = p->planned_braking;
    }
    if (!p->following) return planner_update(inst, p, m, r, t, out);
    p->target += r - p->r;
    p->r = r;
    um = p->target > state[0] ? p->drive : -p->drive;
    sign = um > 0.0 ? 1.0 : -1.0;
    memcpy(z, state, sizeof z);
    for (int n = 0; n < (int)PLANNER_SUBSTEPS; n++) {
        if (sign * (p->target - z[0]) <= sign * plan_blend_distance(p, m, p->voltage, z, um, p->follow_braking)) {
            p->following = 0;
            if (plan_braking(inst, p, m, state, p->target, p->follow_braking, t, &p->plan)) return 1;
            p->k = 0;
            return planner_update(inst, p, m, r, t, out);
        }
        plan_rk4(p, m, p->voltage, z, um, p->h, z);
    }
    plan_jerk(p, m, p->voltage, state, um, &a, &j);
    out[0] = state[0];
    out[1] = state[1];
    out[2] = model_acceleration(m, state[0], state[1], state[2], 0.0);
    out[3] = j;
    return 0;
}

/* the planner's parameters (setpoint_*), checked as TrajectoryPlanner checks them, and its reset at
 * rest on the reference. Returns 0, or 1 after cfmu_error. */
static int setup_planner(CfmuInstance *inst, Controller *c)
{
    const double *v = inst->v;
    Planner *p = &c->planner;
    p->margin = v[VR_setpoint_duty_margin];
    p->braking = v[VR_setpoint_braking_time];
    if (!(p->margin > 0.0 && p->margin <= 1.0)) {
        cfmu_error(inst, "%s: setpoint_duty_margin must be in (0, 1], got %g", inst->name, p->margin);
        return 1;
    }
    if (!(p->braking > 0.0 && isfinite(p->braking))) {
        cfmu_error(inst, "%s: setpoint_braking_time must be > 0 s, got %g", inst->name, p->braking);
        return 1;
    }
    if (!(v[VR_setpoint_drive_margin] > 0.0 && v[VR_setpoint_drive_margin] <= 1.0)) {
        cfmu_error(inst, "%s: setpoint_drive_margin must be in (0, 1], got %g", inst->name,
                   v[VR_setpoint_drive_margin]);
        return 1;
    }
    p->on = c->variant == DEFAULT && v[VR_setpoint_planner] != 0.0;
    p->feedback = p->on && v[VR_setpoint_feedback] != 0.0;
    p->drive = p->feedback ? v[VR_setpoint_drive_margin] : p->margin; /* TripleStepController's choice */
    p->planned_braking = p->follow_braking = p->braking;
    p->veps = v[VR_model_friction_velocity_scale];
    p->ts = c->ts;
    p->h = c->ts / PLANNER_SUBSTEPS;
    p->threshold = v[VR_jump_threshold];
    p->voltage = c->battery.nominal;
    p->r = v[VR_position_ref];
    return 0;
}

/* -- the observer (observer.py) -------------------------------------------------------------- */
static void observer_correct(Controller *c, double position, double current)
{
    const double ip = position - c->x[0], ic = current - c->x[2];
    for (int i = 0; i < 4; i++) c->x[i] = c->x[i] + c->k[i][0] * ip + c->k[i][1] * ic;
}

/* returns d x3_prior / d(vbat u) [A/V]: s' = (1 - va'(x3) s)/La, the derivative of (5c), same substeps;
 * *resistance_sensitivity = d x3_prior / d R [A/Ohm] when the resistance is estimated (supply.py, S2) */
static double observer_predict(Controller *c, double duty, double vbat, double *resistance_sensitivity)
{
    const Model *m = &c->model;
    double x1 = c->x[0], x2 = c->x[1], x3 = c->x[2], sensitivity = 0.0, rs = 0.0;
    const double d = c->x[3], dt = c->ts / c->substeps, drive = vbat * duty;
    for (int s = 0; s < c->substeps; s++) {
        double dv, v = va(m, x3, &dv), x2_next;
        const double x3_next = x3 + dt * (drive - m->emf * x2 - v) / (m->inductance + dt * dv); /* (5c) */
        sensitivity += dt * (1.0 - dv * sensitivity) / (m->inductance + dt * dv);
        if (m->shifted) rs = rs - dt * (x3_next + dv * rs) / (m->inductance + dt * dv); /* supply (S2) */
        const double fs = x1 < m->x0 ? 0.0 : ((m->c3 * x1 + m->c2) * x1 + m->c1) * x1 + m->c0;
        const double force = m->thrust * x3 - fs - d;                    /* (5b) without friction */
        const double level = friction_level(m, x1);                      /* (36)-(37) */
        if (x2 == 0.0) {
            x2_next = fabs(force) <= level ? 0.0 : dt * (force - copysign(level, force)) / m->mass;
        } else {
            const double direction = x2 > 0.0 ? 1.0 : -1.0;
            x2_next = x2 + dt * (force - direction * level - m->viscous * x2) / m->mass;
            if (x2_next * direction < 0.0) x2_next = 0.0;                /* stops at zero speed */
        }
        x1 += 0.5 * dt * (x2 + x2_next);
        x2 = x2_next;
        x3 = x3_next;
    }
    c->x[0] = x1; c->x[1] = x2; c->x[2] = x3;
    *resistance_sensitivity = rs;
    return sensitivity;
}

/* -- the battery estimator (battery.py): nu = z3 - x3_prior, g = P phi / (phi^2 P + R),
 * v <- clamp(v + g nu), P <- (1 - g phi) P; returns phi (v_new - v_old), the shift of x3_prior */
static double battery_correct(Battery *b, double innovation)
{
    const double v = b->v, p = b->p, phi = b->phi;
    const double gain = p * phi / (phi * phi * p + b->r);
    double estimate = v + gain * innovation;
    estimate = estimate < b->low ? b->low : estimate > b->high ? b->high : estimate;
    b->v = estimate;
    b->p = (1.0 - gain * phi) * p;
    return phi * (estimate - v);
}

/* P + q, at most P0; phi = u s and R = R0 + (e_V s)^2 + (e_L (x3_prior - x3_hat))^2 for the next
 * correction (s: the sensitivity to the drive voltage from observer_predict) */
static void battery_predict(Battery *b, double duty, double sensitivity, double change)
{
    const double p = b->p + b->q, voltage_error = b->ve * sensitivity, change_error = b->le * change;
    b->p = p > b->p0 ? b->p0 : p;
    b->phi = duty * sensitivity;
    b->r = b->r0 + voltage_error * voltage_error + change_error * change_error;
}

/* -- part "supply": (vbat, R) together (supply.py, K1-K4) ---------------------------------------- */
/* a = P phi, S = phi' a + R, g = a / S; theta <- clamp(theta + g nu), P <- P - g a'; with the battery
 * measured vbat is `voltage` (P_V = 0). Returns phi' (theta_new - theta_old), the shift of x3_prior. */
static double supply_correct(Supply *e, double innovation, int measured, double voltage)
{
    const double v = measured ? voltage : e->v, r = e->r, pvv = e->pvv, pvr = e->pvr, prr = e->prr;
    const double fv = e->fv, fr = e->fr;
    const double a = pvv * fv + pvr * fr, b = pvr * fv + prr * fr;
    const double s = fv * a + fr * b + e->n;
    const double gv = a / s, gr = b / s;
    double v_new = v + gv * innovation, r_new = r + gr * innovation;
    v_new = v_new < e->vlow ? e->vlow : v_new > e->vhigh ? e->vhigh : v_new;
    r_new = r_new < e->rlow ? e->rlow : r_new > e->rhigh ? e->rhigh : r_new;
    e->v = v_new;
    e->r = r_new;
    e->pvv = pvv - gv * a;
    e->pvr = pvr - gv * b;
    e->prr = prr - gr * b;
    return fv * (v_new - v) + fr * (r_new - r);
}

/* P + diag(q), each diagonal at most its P0 (the off-diagonal scaled by sqrt of the caps' ratios);
 * phi = (u s_V, s_R); R = R0 + (e_V s_V)^2 + (e_E x2 s_V)^2 + (e_C (x2_hat - x2_prior) s_V)^2
 * + (e_L (x3_prior - x3_hat))^2 (supply.py, R2) */
static void supply_predict(Supply *e, double duty, double sensitivity, double resistance_sensitivity,
                           double change, double speed, double correction)
{
    double pvv = e->pvv + e->qv, prr = e->prr + e->qr, ratio = 1.0;
    if (pvv > e->p0v) { ratio = e->p0v / pvv; pvv = e->p0v; }
    if (prr > e->p0r) { ratio = ratio * (e->p0r / prr); prr = e->p0r; }
    if (ratio < 1.0) e->pvr = e->pvr * sqrt(ratio);
    e->pvv = pvv;
    e->prr = prr;
    {
        const double winding = e->ve * sensitivity, change_error = e->le * change;
        const double emf = e->ee * speed * sensitivity, lag = e->ce * correction * sensitivity;
        e->fv = duty * sensitivity;
        e->fr = resistance_sensitivity;
        e->n = e->n0 + winding * winding + emf * emf + lag * lag + change_error * change_error;
    }
}

/* -- small dense linear algebra for setup ---------------------------------------------------- */
static void matmul(int n, const double *a, const double *b, double *out) /* out = a b, n x n */
{
    double t[16];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += a[i * n + k] * b[k * n + j];
            t[i * n + j] = s;
        }
    memcpy(out, t, sizeof(double) * n * n);
}

/* exp(a) (n <= 4): scaling to a 1-norm <= 1/2, Taylor series to convergence, squaring */
static void expm(int n, const double *a, double *out)
{
    double norm = 0.0, scaled[16], term[16];
    int squarings = 0;
    for (int j = 0; j < n; j++) {
        double col = 0.0;
        for (int i = 0; i < n; i++) col += fabs(a[i * n + j]);
        if (col > norm) norm = col;
    }
    while (norm > 0.5) { norm *= 0.5; squarings++; }
    for (int i = 0; i < n * n; i++) scaled[i] = ldexp(a[i], -squarings);
    for (int i = 0; i < n * n; i++) out[i] = term[i] = (i % (n + 1) == 0) ? 1.0 : 0.0;
    for (int k = 1; k <= 30; k++) {
        matmul(n, term, scaled, term);
        for (int i = 0; i < n * n; i++) { term[i] /= k; out[i] += term[i]; }
    }
    for (int s = 0; s < squarings; s++) matmul(n, out, out, out);
}

/* zoh.companion_zoh: Ad of the chain with characteristic polynomial rate^n q(s/rate), q monic with
 * coefficients c_0..c_(n-1), computed in the scaled state and unscaled: Ad_ij = Ad_scaled_ij rate^(i-j) */
static void companion_zoh(int n, const double *coefficients, double rate, double ts, double *ad)
{
    double a[16] = {0.0};
    for (int i = 0; i + 1 < n; i++) a[i * n + i + 1] = rate * ts;
    for (int j = 0; j < n; j++) a[(n - 1) * n + j] = rate * ts * -coefficients[j];
    expm(n, a, ad);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) ad[i * n + j] *= pow(rate, i - j);
}

/* observer.observer_gain: K (4x2) of the linear model at linearization_position, from the discrete
 * Riccati equation of the prior covariance, P = Ad P Ad' - Ad P C' (C P C' + R)^-1 C P Ad' + Q,
 * iterated to its fixed point (C picks x1 and x3). Returns 0, or 1 after cfmu_error. */
static int observer_gain(CfmuInstance *inst, Controller *c, const double r_diag[2])
{
    const Model *m = &c->model;
    const double *v = inst->v, ts = c->ts;
    const double x_lin = v[VR_observer_linearization_position];
    const double current = spring_force(m, x_lin) / m->thrust;
    double dva, a[16] = {0.0}, ad[16], q[16], p[16], force[4], volt[4];
    va(m, current, &dva);
    a[1] = 1.0;
    a[4] = -spring_stiffness(m, x_lin) / m->mass; a[5] = -m->viscous / m->mass;
    a[6] = m->thrust / m->mass; a[7] = -1.0 / m->mass;
    a[9] = -m->emf / m->inductance; a[10] = -dva / m->inductance;
    for (int i = 0; i < 16; i++) a[i] *= ts;
    expm(4, a, ad);
    force[0] = ts * ts / (2.0 * m->mass) * v[VR_observer_force_noise];
    force[1] = ts / m->mass * v[VR_observer_force_noise];
    force[2] = force[3] = 0.0;
    volt[0] = volt[1] = volt[3] = 0.0;
    volt[2] = ts / m->inductance * v[VR_observer_voltage_noise];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) q[i * 4 + j] = force[i] * force[j] + volt[i] * volt[j];
    q[15] += v[VR_observer_disturbance_noise] * v[VR_observer_disturbance_noise];
    if (!(r_diag[0] > 0.0 && r_diag[1] > 0.0)) {
        cfmu_error(inst, "observer: measurement noise must be > 0 (sensor noise or ADC quantization)");
        return 1;
    }
    memcpy(p, q, sizeof p);
    for (int it = 0; it < 1000000; it++) {
        /* S = C P C' + R (2x2), G = Ad P C' (4x2), P_next = Ad P Ad' - G S^-1 G' + Q */
        double s00 = p[0] + r_diag[0], s01 = p[2], s10 = p[8], s11 = p[10] + r_diag[1], det, g[4][2], apa[16];
        double next[16], change = 0.0, size = 0.0, pt[16];
        for (int i = 0; i < 4; i++) {
            g[i][0] = g[i][1] = 0.0;
            for (int k = 0; k < 4; k++) { g[i][0] += ad[i * 4 + k] * p[k * 4 + 0]; g[i][1] += ad[i * 4 + k] * p[k * 4 + 2]; }
        }
        det = s00 * s11 - s01 * s10;
        matmul(4, ad, p, apa);
        for (int i = 0; i < 4; i++)
            for (int j = 0; j < 4; j++) pt[i * 4 + j] = ad[j * 4 + i];
        matmul(4, apa, pt, apa);
        for (int i = 0; i < 4; i++)
            for (int j = 0; j < 4; j++) {
                const double h0 = (s11 * g[j][0] - s01 * g[j][1]) / det, h1 = (-s10 * g[j][0] + s00 * g[j][1]) / det;
                next[i * 4 + j] = apa[i * 4 + j] - (g[i][0] * h0 + g[i][1] * h1) + q[i * 4 + j];
            }
        for (int i = 0; i < 4; i++)
            for (int j = i + 1; j < 4; j++) /* keep it symmetric */
                next[i * 4 + j] = next[j * 4 + i] = 0.5 * (next[i * 4 + j] + next[j * 4 + i]);
        for (int i = 0; i < 16; i++) {
            if (fabs(next[i] - p[i]) > change) change = fabs(next[i] - p[i]);
            if (fabs(next[i]) > size) size = fabs(next[i]);
        }
        memcpy(p, next, sizeof p);
        if (!isfinite(change)) break;
        if (change <= 1e-15 * size) {
            /* K = P C' (C P C' + R)^-1 */
            const double t00 = p[0] + r_diag[0], t01 = p[2], t10 = p[8], t11 = p[10] + r_diag[1];
            const double dt = t00 * t11 - t01 * t10;
            double mcl[16], norm = 0.0;
            for (int i = 0; i < 4; i++) {
                c->k[i][0] = (p[i * 4 + 0] * t11 - p[i * 4 + 2] * t10) / dt;
                c->k[i][1] = (-p[i * 4 + 0] * t01 + p[i * 4 + 2] * t00) / dt;
            }
            /* the estimation error map Ad (I - K C) must be stable: its 2^40-th power vanishes */
            for (int i = 0; i < 4; i++)
                for (int j = 0; j < 4; j++) {
                    double ikc = (i == j ? 1.0 : 0.0) - (j == 0 ? c->k[i][0] : j == 2 ? c->k[i][1] : 0.0);
                    pt[i * 4 + j] = ikc;
                }
            matmul(4, ad, pt, mcl);
            for (int s = 0; s < 40; s++) matmul(4, mcl, mcl, mcl);
            for (int i = 0; i < 16; i++) norm += fabs(mcl[i]);
            if (!(norm < 1e-3)) {
                cfmu_error(inst, "observer: gain does not stabilize the estimation error");
                return 1;
            }
            return 0;
        }
    }
    cfmu_error(inst, "observer: no Kalman gain (Riccati iteration did not converge)");
    return 1;
}

/* -- setup: parameters -> the controller at rest ---------------------------------------------- */
/* The battery parameters of every variant: measured or not, the nominal vbat, the clamp (checked as
 * the Python FMU checks it). Returns 0, or 1 after cfmu_error. */
static int battery_parameters(CfmuInstance *inst, Battery *b)
{
    const double *v = inst->v;
    b->measured = v[VR_battery_measured] != 0.0;
    b->nominal = v[VR_model_battery_voltage];
    b->low = v[VR_battery_minimum];
    b->high = v[VR_battery_maximum];
    if (!(b->high > b->low && b->low > 0.0)) {
        cfmu_error(inst, "battery_maximum must be > battery_minimum > 0 V, got %g and %g", b->high, b->low);
        return 1;
    }
    return 0;
}

/* The default variant's estimator of an unmeasured battery (TripleStepController: R = the current's
 * measurement variance, the observer's, plus the innovation noise^2), at its prior. */
static void setup_battery(CfmuInstance *inst, Battery *b, double current_variance)
{
    const double *v = inst->v;
    const double deviation = v[VR_battery_prior_deviation], drift = v[VR_battery_drift];
    const double noise = v[VR_battery_innovation_noise];
    b->estimating = !b->measured;
    b->p0 = deviation * deviation;
    b->q = drift * drift;
    b->r0 = b->r = current_variance + noise * noise;
    b->le = v[VR_battery_inductance_error];
    b->ve = v[VR_battery_winding_error];
    b->v = b->nominal;
    b->p = b->p0;
    b->phi = 0.0;
}

/* Part "supply": the clamp of the resistance estimate, every variant (settings.check_resistance_range).
 * Returns 0, or 1 after cfmu_error. */
static int supply_parameters(CfmuInstance *inst, Supply *e)
{
    const double *v = inst->v;
    double table_min = 0.0, y[N_KNOTS], sl[N_KNOTS];
    e->rlow = v[VR_resistance_minimum];
    e->rhigh = v[VR_resistance_maximum];
    if (!(e->rhigh > e->rlow && e->rlow > 0.0)) {
        cfmu_error(inst, "resistance_maximum must be > resistance_minimum > 0 Ohm, got %g and %g", e->rhigh, e->rlow);
        return 1;
    }
    if (va_winding(VA_CURRENT, VA_VOLTAGE, VA_SLOPE, N_KNOTS, VA_RESISTANCE, e->rlow, y, sl, &table_min)) {
        cfmu_error(inst, "%s: resistance_minimum %g Ohm makes va(x3) decrease (the table's own resistance is %g "
                   "Ohm, its smallest slope %g V/A)", inst->name, e->rlow, VA_RESISTANCE, table_min);
        return 1;
    }
    return 0;
}

/* Part "supply": the joint estimator of (vbat, R) (TripleStepController with resistance_estimated, the
 * default variant), at its prior. */
static void setup_supply(CfmuInstance *inst, Controller *c, double current_variance)
{
    const double *v = inst->v;
    Supply *e = &c->supply;
    const double deviation = v[VR_battery_prior_deviation], drift = v[VR_battery_drift];
    const double noise = v[VR_battery_innovation_noise], rdev = v[VR_resistance_prior_deviation];
    const double rdrift = v[VR_resistance_drift];
    if (v[VR_resistance_estimated] == 0.0) return;
    e->estimating = 1;
    c->battery.estimating = 0; /* the joint filter estimates vbat too (or reads it, measured) */
    e->r_model = v[VR_model_armature_resistance];
    e->p0v = c->battery.measured ? 0.0 : deviation * deviation;
    e->p0r = rdev * rdev;
    e->qv = c->battery.measured ? 0.0 : drift * drift;
    e->qr = rdrift * rdrift;
    e->n0 = e->n = current_variance + noise * noise;
    e->le = v[VR_battery_inductance_error];
    e->ve = v[VR_battery_winding_error];
    e->ee = v[VR_resistance_emf_error] * c->model.emf;
    e->ce = v[VR_resistance_correction_error] * c->model.emf;
    e->vlow = c->battery.low;
    e->vhigh = c->battery.high;
    e->v = c->battery.nominal;
    e->r = e->r_model;
    e->pvv = e->p0v;
    e->pvr = 0.0;
    e->prr = e->p0r;
    e->fv = e->fr = 0.0;
    c->model.shifted = 1; /* after the observer gain: it is the table's (model.estimate_resistance) */
    c->model.shift = 0.0;
}

/* The spring contact point (spring.SpringLoad.from_coefficients, spring_root.h): the shipped
 * coefficients' x0 is the constant SPRING_X0 (numpy's), others are solved by spring_rising_root (as
 * ClutchActuatorC). */
static int contact_point(CfmuInstance *inst, Model *m)
{
    if (m->c0 == CFMU_VARIABLES[VR_model_spring_c0].start && m->c1 == CFMU_VARIABLES[VR_model_spring_c1].start &&
        m->c2 == CFMU_VARIABLES[VR_model_spring_c2].start && m->c3 == CFMU_VARIABLES[VR_model_spring_c3].start) {
        m->x0 = SPRING_X0;
        return 0;
    }
    if (spring_rising_root(m->c0, m->c1, m->c2, m->c3, SPRING_X0_MAX, &m->x0) == 0) return 0;
    cfmu_error(inst, "%s: spring polynomial has no contact point (rising root) within 0..20 mm", inst->name);
    return 1;
}

static int positive(CfmuInstance *inst, int vr, const char *unit) /* unit: "" where the name says it */
{
    if (inst->v[vr] > 0.0) return 1;
    cfmu_error(inst, "%s must be > 0%s%s, got %g", CFMU_VARIABLES[vr].name, *unit ? " " : "", unit, inst->v[vr]);
    return 0;
}

/* The law's gains: a gain at the default variant's value (its start) takes the selected variant's
 * value from controller.toml (VARIANT_GAINS); the Python FMU follows the variant for the gains the
 * host did not set, so the two differ only for a gain set explicitly to the default's value.
 * Then the Routh conditions (21) and k3 > 1/2 (settings.check_law_gains). */
static int law_gains(CfmuInstance *inst, Controller *c)
{
    static const char *const names[N_VARIANTS] = {"default", "paper", "full", "filtered"};
    const double *v = inst->v;
    const double *g = c->gains;
    for (int i = 0; i < N_GAINS; i++) {
        const int vr = VR_k0 + i;
        c->gains[i] = v[vr] == CFMU_VARIABLES[vr].start ? VARIANT_GAINS[c->variant * N_GAINS + i] : v[vr];
    }
    if (!(g[K0] < 0.0)) { cfmu_error(inst, "variant '%s': k0 must be < 0 (Routh, eq. 21), got %g", names[c->variant], g[K0]); return 1; }
    if (!(g[K2] < 0.0)) { cfmu_error(inst, "variant '%s': k2 must be < 0 (Routh, eq. 21), got %g", names[c->variant], g[K2]); return 1; }
    if (!(g[K0] + g[K1] * g[K2] > 0.0)) {
        cfmu_error(inst, "variant '%s': k0 + k1*k2 must be > 0 (Routh, eq. 21), got %g", names[c->variant], g[K0] + g[K1] * g[K2]);
        return 1;
    }
    if (!(g[K3] > 0.5)) {
        cfmu_error(inst, "variant '%s': k3 must be > 0.5 (robustness, k3 > gamma + 1/2), got %g", names[c->variant], g[K3]);
        return 1;
    }
    for (int i = OMEGA_N; i <= TRACKING; i++)
        if (!(g[i] > 0.0)) { cfmu_error(inst, "variant '%s': %s must be > 0, got %g", names[c->variant], CFMU_VARIABLES[VR_k0 + i].name, g[i]); return 1; }
    return 0;
}

static int setup_controller(CfmuInstance *inst, Controller *c)
{
    const double *v = inst->v;
    Model *m = &c->model;
    const double lead = 2.0 * M_PI / v[VR_model_screw_lead];
    double r_diag[2];
    memset(c, 0, sizeof *c);
    for (int vr = 0; vr < CFMU_N_VARIABLES; vr++) /* fmi2Set refuses them; start values are not set */
        if (CFMU_VARIABLES[vr].above_min && !positive(inst, vr, "")) return 1;
    c->ts = v[VR_sample_time];
    c->variant = (int)v[VR_variant];
    c->full = c->variant == DEFAULT || c->variant == FULL;
    c->substeps = (int)v[VR_observer_substeps];
    m->thrust = lead * v[VR_model_torque_constant];
    m->emf = lead * v[VR_model_back_emf_constant];
    m->mass = v[VR_model_mass] + lead * lead * v[VR_model_rotor_inertia];
    m->inductance = v[VR_model_inductance];
    m->c0 = v[VR_model_spring_c0]; m->c1 = v[VR_model_spring_c1];
    m->c2 = v[VR_model_spring_c2]; m->c3 = v[VR_model_spring_c3];
    if (contact_point(inst, m)) return 1; /* x0 of the unscaled polynomial (spring.SpringLoad.from_parameters) */
    m->c0 *= v[VR_model_spring_scale]; m->c1 *= v[VR_model_spring_scale];
    m->c2 *= v[VR_model_spring_scale]; m->c3 *= v[VR_model_spring_scale];
    {
        double table_min = 0.0;
        if (va_winding(VA_CURRENT, VA_VOLTAGE, VA_SLOPE, N_KNOTS, VA_RESISTANCE, v[VR_model_armature_resistance],
                       m->va_voltage, m->va_slope, &table_min)) {
            cfmu_error(inst, "%s: [armature_resistance] %g Ohm makes va(x3) decrease (the table's own resistance "
                       "is %g Ohm, its smallest slope %g V/A)", inst->name, v[VR_model_armature_resistance],
                       VA_RESISTANCE, table_min);
            return 1;
        }
    }
    m->coulomb = v[VR_model_coulomb_friction] + lead * v[VR_model_motor_friction_torque];
    m->load_slope = v[VR_model_load_friction_slope];
    m->viscous = v[VR_model_viscous_friction];
    if (!(v[VR_adc_position_max] > v[VR_adc_position_min] && v[VR_adc_current_max] > v[VR_adc_current_min])) {
        cfmu_error(inst, "ADC ranges must have max > min");
        return 1;
    }
    c->adc.enabled = v[VR_adc_enabled] != 0.0;
    c->adc.low[0] = v[VR_adc_position_min];
    c->adc.lsb[0] = ldexp(v[VR_adc_position_max] - v[VR_adc_position_min], -(int)v[VR_adc_position_bits]);
    c->adc.top[0] = ldexp(1.0, (int)v[VR_adc_position_bits]) - 1.0;
    c->adc.low[1] = v[VR_adc_current_min];
    c->adc.lsb[1] = ldexp(v[VR_adc_current_max] - v[VR_adc_current_min], -(int)v[VR_adc_current_bits]);
    c->adc.top[1] = ldexp(1.0, (int)v[VR_adc_current_bits]) - 1.0;
    c->noise.rms[0] = v[VR_sensor_position_noise];
    c->noise.rms[1] = v[VR_sensor_current_noise];
    c->noise.enabled = v[VR_sensor_noise] != 0.0 && (c->noise.rms[0] > 0.0 || c->noise.rms[1] > 0.0);
    if (v[VR_sensor_noise] != 0.0) { /* cfmu refuses a set below the variable's min 0; a guard */
        if (!(v[VR_noise_seed] >= 0.0)) { cfmu_error(inst, "noise_seed must be >= 0, got %.0f", v[VR_noise_seed]); return 1; }
        numpy_pcg64_seed(&c->noise.rng, (uint64_t)v[VR_noise_seed]);
    }
    if (law_gains(inst, c)) return 1;
    if (battery_parameters(inst, &c->battery)) return 1;
    if (supply_parameters(inst, &c->supply)) return 1;
    c->vbat = c->battery.nominal;
    c->resistance = v[VR_model_armature_resistance];
    if (setup_planner(inst, c)) return 1;
    if (c->variant == DEFAULT) {
        static const double fourfold[4] = {1.0, 4.0, 6.0, 4.0}; /* (sigma + 1)^4 */
        for (int i = 0; i < 2; i++) { /* measurement noise: the sensor's plus the ADC's lsb^2/12 */
            const double sensor = i == 0 ? v[VR_sensor_position_noise] : v[VR_sensor_current_noise];
            r_diag[i] = sensor * sensor + (c->adc.enabled ? c->adc.lsb[i] * c->adc.lsb[i] / 12.0 : 0.0);
        }
        if (observer_gain(inst, c, r_diag)) return 1;
        setup_battery(inst, &c->battery, r_diag[1]);
        setup_supply(inst, c, r_diag[1]);
        if (!positive(inst, VR_setpoint_pole, "rad/s")) return 1;
        if (!(v[VR_jump_threshold] >= 0.0)) { cfmu_error(inst, "jump_threshold must be >= 0 m"); return 1; }
        companion_zoh(4, fourfold, v[VR_setpoint_pole], c->ts, c->setpoint.ad);
        c->setpoint.threshold = v[VR_jump_threshold];
    } else {
        const double quadratic[2] = {1.0, 2.0 * c->gains[XI]}; /* sigma^2 + 2 xi sigma + 1 */
        double ad[4];
        companion_zoh(2, quadratic, c->gains[OMEGA_N], c->ts, ad);
        c->reference_filter.a00 = c->position_filter.a00 = ad[0];
        c->reference_filter.a01 = c->position_filter.a01 = ad[1];
        c->reference_filter.a10 = c->position_filter.a10 = ad[2];
        c->reference_filter.a11 = c->position_filter.a11 = ad[3];
    }
    { /* at rest on the measured position and current (triple_step.reset) */
        const double z_pos = adc_quantize(&c->adc, 0, v[VR_position]), z_cur = adc_quantize(&c->adc, 1, v[VR_current]);
        if (c->variant == DEFAULT) {
            c->x[0] = z_pos; c->x[1] = 0.0; c->x[2] = z_cur; c->x[3] = 0.0;
            c->setpoint.r = v[VR_position_ref];
        } else {
            c->reference_filter.y = v[VR_position_ref];
            c->position_filter.y = z_pos;
        }
    }
    return 0;
}

/* One sample (triple_step.sample) with the inputs now, at time t [s]: the applied duty [1] into
 * c->duty. Returns 0, or 1 after cfmu_error (the set-point planner refused a target). */
static int sample(CfmuInstance *inst, Controller *c, double t)
{
    const double *v = inst->v;
    double z[2], z_pos, z_cur, ref[4], x[3], e[3], u, applied, vbat = v[VR_battery_voltage], x2_prior = 0.0;
    measure(c, v[VR_position], v[VR_current], z);
    z_pos = z[0];
    z_cur = z[1];
    if (c->battery.estimating) { /* battery.py: vbat from the current innovation, the prior moved with it */
        c->x[2] = c->x[2] + battery_correct(&c->battery, z_cur - c->x[2]);
        vbat = c->battery.v;
    } else if (c->supply.estimating) { /* supply.py: (vbat, R) from the innovation; va shifted to R_hat */
        c->x[2] = c->x[2] + supply_correct(&c->supply, z_cur - c->x[2], c->battery.measured, vbat);
        vbat = c->supply.v;
        c->resistance = c->supply.r;
        c->model.shift = c->resistance - c->supply.r_model;
    } else if (!c->battery.measured) {
        vbat = c->battery.nominal;
    }
    if (c->variant == DEFAULT) {
        x2_prior = c->x[1]; /* part "supply": the speed correction */
        observer_correct(c, z_pos, z_cur);
        if (c->planner.on) { /* planner.py (plannerc's part): it plans with the vbat the law uses */
            c->planner.voltage = vbat;
            if (c->planner.feedback ? planner_follow(inst, &c->planner, &c->model, v[VR_position_ref], c->x, t, ref)
                                    : planner_update(inst, &c->planner, &c->model, v[VR_position_ref], t, ref))
                return 1;
        } else {
            setpoint_update(&c->setpoint, c->ts, v[VR_position_ref], ref);
        }
        e[0] = ref[0] - c->x[0];
        e[1] = ref[1] - c->x[1];
        e[2] = ref[2] - model_acceleration(&c->model, c->x[0], c->x[1], c->x[2], c->x[3]);
        x[0] = c->x[0]; x[1] = c->x[1]; x[2] = c->x[2];
    } else {
        double y[4];
        shaping_update(&c->reference_filter, c->gains[OMEGA_N], c->gains[XI], v[VR_position_ref], ref);
        shaping_update(&c->position_filter, c->gains[OMEGA_N], c->gains[XI], z_pos, y);
        e[0] = ref[0] - y[0]; e[1] = ref[1] - y[1]; e[2] = ref[2] - y[2];
        x[0] = y[0]; x[1] = y[1]; x[2] = z_cur;
    }
    u = law_terms(c, x, ref, e, c->integral, vbat);
    applied = u < -1.0 ? -1.0 : u > 1.0 ? 1.0 : u;
    c->integral = back_calculation(c, e[0], u, applied, vbat);
    if (c->variant == DEFAULT) {
        double resistance_sensitivity;
        const double sensitivity = observer_predict(c, applied, vbat, &resistance_sensitivity);
        if (c->battery.estimating) battery_predict(&c->battery, applied, sensitivity, c->x[2] - x[2]);
        else if (c->supply.estimating) /* part "supply" */
            supply_predict(&c->supply, applied, sensitivity, resistance_sensitivity, c->x[2] - x[2], c->x[1],
                           x[1] - x2_prior);
    }
    c->vbat = vbat;
    c->unsaturated = u;
    c->speed = x[1];
    c->duty = applied;
    return 0;
}

static void set_outputs(CfmuInstance *inst, const Controller *c)
{
    inst->v[VR_u] = c->duty;
    inst->v[VR_velocity_estimate] = c->variant == DEFAULT ? c->x[1] : c->speed;
    inst->v[VR_force_estimate] = c->variant == DEFAULT ? c->x[3] : 0.0;
    inst->v[VR_battery_voltage_estimate] = c->vbat;
    inst->v[VR_armature_resistance_estimate] = c->resistance;
}

int cfmu_model_outputs(CfmuInstance *inst)
{
    CfmuModel *m = inst->m;
    if (m->sample_due && inst->phase == CFMU_STEP_MODE) { /* the first get at a sample instant takes it */
        if (sample(inst, &m->ctl, inst->time)) return 1;
        m->sample_due = 0;
    } else if (m->sample_due) { /* initialization: the first sample previewed on a copy */
        Controller pending = m->ctl;
        if (sample(inst, &pending, inst->time)) return 1;
        set_outputs(inst, &pending);
        return 0;
    }
    set_outputs(inst, &m->ctl);
    return 0;
}

int cfmu_model_setup(CfmuInstance *inst)
{
    if (setup_controller(inst, &inst->m->ctl)) return 1;
    inst->m->start_time = inst->time;
    inst->m->sample_due = 1; /* the start time is a sample instant */
    return cfmu_model_outputs(inst);
}

int cfmu_model_step(CfmuInstance *inst, double t, double h)
{
    CfmuModel *m = inst->m;
    const double ts = m->ctl.ts;
    const double start = (t - m->start_time) / ts, end = (t + h - m->start_time) / ts;
    const double inner = floor(start + GRID_TOLERANCE) + 1.0; /* the first sample instant after t */
    if (inner < end - GRID_TOLERANCE) {
        cfmu_error(inst,
                   "doStep from t = %.9g s over %.9g s spans the sample instant t = %.9g s: communication "
                   "points must include every sample instant (sample_time = %g s); use a step of sample_time "
                   "or a divisor of it",
                   t, h, m->start_time + inner * ts, ts);
        return 1;
    }
    if (m->sample_due && sample(inst, &m->ctl, t)) return 1; /* not read at this instant: taken with the inputs now */
    m->sample_due = fabs(end - nearbyint(end)) <= GRID_TOLERANCE;
    set_outputs(inst, &m->ctl);
    inst->dirty = m->sample_due; /* the next sample waits for the first get or the next step */
    return 0;
}

/* The test hooks' instance: the start values with n parameters changed (value references vrs, values),
 * the reference position_ref [m] if given, the default variant, set up. Returns its controller, or
 * NULL if the parameters are refused (the reason is not delivered: no logger). One static instance
 * (large: not on the stack; the tests call the hooks from one thread). */
static CfmuInstance hook_instance;
static CfmuModel hook_model;

static Controller *hook_controller(const char *name, const int *vrs, const double *values, int n,
                                   const double *position_ref)
{
    CfmuInstance *inst = &hook_instance;
    memset(inst, 0, sizeof *inst);
    inst->name = (char *)name;
    inst->m = &hook_model;
    for (int i = 0; i < CFMU_N_VARIABLES; i++) inst->v[i] = CFMU_VARIABLES[i].start;
    for (int i = 0; i < n; i++) {
        if (vrs[i] < 0 || vrs[i] >= CFMU_N_VARIABLES) return NULL;
        inst->v[vrs[i]] = values[i];
    }
    inst->v[VR_variant] = DEFAULT;
    if (position_ref != NULL) inst->v[VR_position_ref] = *position_ref;
    return setup_controller(inst, &hook_model.ctl) ? NULL : &hook_model.ctl;
}

/* The observer gain K (row major, 4x2, into k_out) of this binary for the start values with n
 * parameters changed (value references vrs, values): exported for the tests (they compare it with
 * observer.observer_gain through ctypes); no FMI function uses it. Returns 0, or 1 if the
 * parameters are refused (the reason is not delivered: no logger). */
#define triple_step_c_observer_gain CFMU_NAME(triple_step_c_observer_gain)
FMI2_Export int triple_step_c_observer_gain(const int *vrs, const double *values, int n, double *k_out);
FMI2_Export int triple_step_c_observer_gain(const int *vrs, const double *values, int n, double *k_out)
{
    const Controller *c = hook_controller("observer_gain", vrs, values, n, NULL);
    if (c == NULL) return 1;
    for (int i = 0; i < 4; i++) {
        k_out[2 * i] = c->k[i][0];
        k_out[2 * i + 1] = c->k[i][1];
    }
    return 0;
}

/* The set-point reference (y*, y*', y*'', y*''') [m, m/s^n] (row major, count x 4, into out) of this
 * binary's default variant for the start values with n parameters changed (vrs, values; the
 * planner with setpoint_planner true, else the shaping), fed the references r[k] [m] with the
 * controller's battery voltage vbat[k] [V] (and, with setpoint_feedback, the observer's states[k] =
 * (x1, x2, x3) [m, m/s, A], row major count x 3, for `follow`): exported for the tests (tests/c_fmus/
 * test_triple_step_c_planner.py compares it with planner.TrajectoryPlanner bit for bit through
 * ctypes); no FMI function uses it (plannerc's part). Returns 0; 1 if the parameters are refused, 2 if
 * the planner refused a target (the reason is not delivered: no logger). */
#define triple_step_c_setpoint CFMU_NAME(triple_step_c_setpoint)
FMI2_Export int triple_step_c_setpoint(const int *vrs, const double *values, int n, const double *r,
                                       const double *vbat, const double *states, int64_t count, double *out);
FMI2_Export int triple_step_c_setpoint(const int *vrs, const double *values, int n, const double *r,
                                       const double *vbat, const double *states, int64_t count, double *out)
{
    Controller *c = hook_controller("setpoint", vrs, values, n, count > 0 ? r : NULL);
    if (c == NULL) return 1;
    for (int64_t k = 0; k < count; k++) {
        if (c->planner.on) {
            c->planner.voltage = vbat[k];
            const int failed = c->planner.feedback
                ? planner_follow(&hook_instance, &c->planner, &c->model, r[k], states + 3 * k, k * c->ts, out + 4 * k)
                : planner_update(&hook_instance, &c->planner, &c->model, r[k], k * c->ts, out + 4 * k);
            if (failed) return 2;
        } else {
            setpoint_update(&c->setpoint, c->ts, r[k], out + 4 * k);
        }
    }
    return 0;
}

/* n standard normals of np.random.Generator(np.random.PCG64(seed)).standard_normal(n) from this
 * binary's numpy_normal.h into out, and how they went (rectangle, wedge, wedge rejected, tail) into
 * paths[4]: exported (FMI2_Export: also from the win64 DLL) for the tests (tests/c_fmus/
 * test_numpy_normal_c.py, through ctypes and under wine); no FMI function uses it. */
#define triple_step_c_standard_normal CFMU_NAME(triple_step_c_standard_normal)
FMI2_Export void triple_step_c_standard_normal(uint64_t seed, int64_t n, double *out, int64_t *paths);
FMI2_Export void triple_step_c_standard_normal(uint64_t seed, int64_t n, double *out, int64_t *paths)
{
    NumpyPcg64 rng;
    NumpyNormalPaths counts = {0, 0, 0, 0};
    numpy_pcg64_seed(&rng, seed);
    for (int64_t i = 0; i < n; i++) out[i] = numpy_standard_normal(&rng, &counts);
    paths[0] = counts.rectangle;
    paths[1] = counts.wedge;
    paths[2] = counts.wedge_rejected;
    paths[3] = counts.tail;
}
