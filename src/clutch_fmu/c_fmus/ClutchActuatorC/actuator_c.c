/*
 * ClutchActuatorC: the electric clutch actuator plant of Gao et al. 2014 in C, on the cfmu layer.
 *
 * The same equations, solver and step control as the Python ClutchActuator (clutch_fmu/plant/dynamics.py,
 * spring.py, friction.py with the regularized friction, voltage_map.py, rodas.py, actuator.py),
 * ported operation by operation so the two agree to rounding (and to the solver's tolerance where a
 * step-size decision flips). Other names and units at the interface (clutch_fmu/c_fmus/actuator_c.py):
 * duty in percent, position in mm, speed in mm/s. SI inside.
 *
 * States x1 position [m], x2 speed [m/s], x3 armature current [A]; inputs u = duty_percent / 100
 * (clipped to [-1, 1]) and F_load [N] (positive pushes towards smaller positions, like the spring):
 *
 *     x1' = x2                                                              (5a)
 *     x2' = ((2 pi/h) Kt x3 - Fs(x1) - Ff - F_load) / m_bar                   (5b)
 *     x3' = (-(2 pi/h) Kv x2 - va(x3) + vbat u) / La                          (5c)
 *     m_bar = m + (2 pi/h)^2 Jm                                             (6a)
 *     Fs(x1) = s (c3 x1^3 + c2 x1^2 + c1 x1 + c0) for x1 >= x0, else 0       (Fig. 4, 35)
 *              s = spring_scale, x0 the contact point of the unscaled polynomial
 *     Ff = sat(F_net + (Fc(x1)/v_eps) x2, Fc(x1)) + b x2                    (36), (38), regularized
 *     F_net = (2 pi/h) Kt x3 - Fs(x1) - F_load, sat(s, L) = max(-L, min(L, s)): a stick damper
 *     saturated at the break-away level (friction.py): sticks (x2 -> 0) while |F_net| < Fc
 *     Fc(x1) = F_coulomb + (2 pi/h) Tmf + k_load max(x1 - x0, 0)            (6b), (37)
 *     va(x3): PCHIP of the table (Fig. 6), slopes as scipy's PchipInterpolator, linear outside,
 *             plus (R - R_table) x3: R = armature_resistance, R_table = VA_RESISTANCE (voltage_map.py)
 *
 * End stops (issue 19 item 1, clutch_fmu/plant/stops.py): x1 stays in [stop_lower_position,
 * stop_upper_position]. The solver lands on a stop (a step that ends beyond it is cut, the crossing
 * located on the step's cubic Hermite interpolant, until it ends beyond by at most atol_position);
 * the impact law v+ = -e v- (e = stop_restitution; inelastic below stop_rest_speed); at rest on a
 * stop with the driving force F = (2 pi/h) Kt x3 - Fs - F_load pushing into it, contact: x1, x2
 * frozen, x3' = (vbat u - va(x3)) / La, the stop force -F, until x3 crosses the release current.
 *
 * Every fmi2DoStep integrates over the communication step with the inputs held by Rodas3 (Sandu et
 * al. 1997), restarting at the step's start but keeping the step size the control chose last.
 * The numbers of the model (parameters, va table, contact point x0, which parameters must be > 0)
 * come from the generated model_variables.h; the solver's coefficients are the method's.
 */

#include <math.h>
#include <stddef.h>

#include "cfmu.h"
#include "spring_root.h"
#include "va_winding.h"

_Static_assert(VA_CURRENT_N == VA_VOLTAGE_N, "the va table needs as many voltages as currents");
_Static_assert(VA_CURRENT_N >= 2, "the va table needs at least two points");

#define N_KNOTS VA_CURRENT_N

/* Rodas3 (rodas.py): (I/(h g) - J) k_i = f(y + sum a_ij k_j) + sum (c_ij/h) k_j;
 * y_new = y + 2 k1 + k3 + k4 (stage-4 point + k4: stiffly accurate), error estimate k4 */
#define GAMMA 0.5
#define A31 2.0
#define A41 2.0
#define A43 1.0
#define C21 4.0
#define C31 1.0
#define C32 (-1.0)
#define C41 1.0
#define C42 (-1.0)
#define C43 (-8.0 / 3.0)
#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 5.0
#define FIRST_STEP 1e-4 /* s: the first step tried after initialization (or the span if shorter) */

struct CfmuModel {
    /* derived from the parameters in cfmu_model_setup */
    double thrust_per_ampere; /* N/A, (2 pi/h) Kt */
    double emf_per_speed;     /* V.s/m, (2 pi/h) Kv */
    double equivalent_mass;   /* kg, m_bar (6a) */
    double battery_voltage;   /* V */
    double inductance;        /* H */
    double c0, c1, c2, c3;    /* spring polynomial, SI (Fig. 4) */
    double x0;                /* m, spring contact point */
    int external_spring;      /* 1: Fs(x1) left out of (5b), the spring's load arrives as F_load */
    double coulomb;           /* N, Coulomb level at zero spring load (6b) */
    double load_slope;        /* N/m (37) */
    double viscous;           /* N.s/m (38) */
    double v_eps;             /* m/s, stick speed scale: stick damping Fc / v_eps */
    double va_voltage[N_KNOTS]; /* V, the table's voltages + (R - R_table) x_k (voltage_map.with_resistance) */
    double va_slope[N_KNOTS];   /* V/A, PCHIP slope at each knot of the table + (R - R_table) */
    double rtol, atol[3];
    double stop_lower, stop_upper; /* m, end stops */
    double restitution;            /* 1, e of v+ = -e v- */
    double rest_speed;             /* m/s: impacts slower than this are inelastic */
    /* state */
    double y[3];      /* x1 [m], x2 [m/s], x3 [A] */
    int contact;      /* +1 resting on the upper stop, -1 on the lower, 0 free */
    double next_step; /* s: step size to try first; 0 = choose one */
    double steps, rejected, rhs_evaluations, jacobian_evaluations;
};
CFMU_MODEL_SIZE

/* -- va(x3): PCHIP as scipy.interpolate.PchipInterpolator (voltage_map.py) ------------------------ */
static double sign(double v) { return v > 0.0 ? 1.0 : v < 0.0 ? -1.0 : 0.0; }

/* scipy's PchipInterpolator._edge_case: one-sided three-point estimate, shape preserving */
static double pchip_edge(double h0, double h1, double m0, double m1)
{
    double d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1);
    if (sign(d) != sign(m0))
        d = 0.0;
    else if (sign(m0) != sign(m1) && fabs(d) > 3.0 * fabs(m0))
        d = 3.0 * m0;
    return d;
}

/* The slopes voltage_map.py keeps: PchipInterpolator(i, v).derivative()(i), i.e. scipy's
 * _find_derivatives at the knots, the last one read from the last interval's polynomial as scipy's
 * PPoly evaluates it. */
static void pchip_slopes(const double *x, const double *y, double *slope)
{
    double h[N_KNOTS - 1], m[N_KNOTS - 1], d[N_KNOTS];
    int n = N_KNOTS;
    for (int k = 0; k < n - 1; k++) {
        h[k] = x[k + 1] - x[k];
        m[k] = (y[k + 1] - y[k]) / h[k];
    }
    if (n == 2) {
        d[0] = d[1] = m[0]; /* two points: linear */
    } else {
        for (int k = 1; k < n - 1; k++) { /* weighted harmonic mean (Fritsch-Carlson, Moler) */
            if (sign(m[k]) != sign(m[k - 1]) || m[k] == 0.0 || m[k - 1] == 0.0) {
                d[k] = 0.0;
            } else {
                double w1 = 2.0 * h[k] + h[k - 1], w2 = h[k] + 2.0 * h[k - 1];
                double whmean = (w1 / m[k - 1] + w2 / m[k]) / (w1 + w2);
                d[k] = 1.0 / whmean;
            }
        }
        d[0] = pchip_edge(h[0], h[1], m[0], m[1]);
        d[n - 1] = pchip_edge(h[n - 2], h[n - 3], m[n - 2], m[n - 3]);
    }
    for (int k = 0; k < n - 1; k++) slope[k] = d[k]; /* the derivative's polynomial at s = 0 */
    { /* CubicHermiteSpline's coefficients of the last interval, derivative at s = h */
        int k = n - 2;
        double s = h[k], slope_k = (y[k + 1] - y[k]) / s;
        double t = (d[k] + d[k + 1] - 2.0 * slope_k) / s;
        double a3 = t / s, a2 = (slope_k - d[k]) / s - t;
        double r = 0.0 + d[k];
        r = r + (2.0 * a2) * s;
        r = r + (3.0 * a3) * (s * s);
        slope[n - 1] = r;
    }
}

/* va(i) [V] and dva/di [V/A] (Fig. 6): cubic Hermite between the knots, linear with the end slopes
 * outside them (voltage_map.VoltageMap.__call__). */
static double va(const struct CfmuModel *m, double i, double *dva)
{
    const double *x = VA_CURRENT, *v = m->va_voltage, *sl = m->va_slope;
    int lo = 0, hi = N_KNOTS; /* k = bisect_right(x, i) - 1 */
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (i < x[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    int k = lo - 1;
    if (k < 0) {
        *dva = sl[0];
        return v[0] + sl[0] * (i - x[0]);
    }
    if (k >= N_KNOTS - 1) {
        *dva = sl[N_KNOTS - 1];
        return v[N_KNOTS - 1] + sl[N_KNOTS - 1] * (i - x[N_KNOTS - 1]);
    }
    double h = x[k + 1] - x[k];
    double t = (i - x[k]) / h;
    double y0 = v[k], y1 = v[k + 1];
    double m0 = sl[k] * h, m1 = sl[k + 1] * h;
    /* the Hermite cubic in power form of t, as voltage_map.py keeps it per interval */
    double c2 = 3.0 * (y1 - y0) - 2.0 * m0 - m1;
    double c3 = 2.0 * (y0 - y1) + m0 + m1;
    *dva = (m0 + t * (2.0 * c2 + t * (3.0 * c3))) / h;
    return y0 + t * (m0 + t * (c2 + t * c3));
}

/* va(i) [V] and its slope [V/A] with this binary's table, outside any instance: exported for the
 * tests (they compare it with scipy's PchipInterpolator through ctypes); no FMI function uses it.
 * Prefixed like the FMI functions when FMI2_FUNCTION_PREFIX is defined (cfmu.h). */
#define clutch_actuator_c_va CFMU_NAME(clutch_actuator_c_va)
double clutch_actuator_c_va(double i, double *dva);
double clutch_actuator_c_va(double i, double *dva)
{
    struct CfmuModel m;
    pchip_slopes(VA_CURRENT, VA_VOLTAGE, m.va_slope);
    for (int k = 0; k < N_KNOTS; k++) m.va_voltage[k] = VA_VOLTAGE[k];
    return va(&m, i, dva);
}

/* The winding's map at resistance R (va_winding.h): the table shifted by (R - R_table) x3 */
static int winding_map(CfmuInstance *c, double resistance)
{
    struct CfmuModel *m = c->m;
    double slope[N_KNOTS], table_min = 0.0;
    pchip_slopes(VA_CURRENT, VA_VOLTAGE, slope);
    if (va_winding(VA_CURRENT, VA_VOLTAGE, slope, N_KNOTS, VA_RESISTANCE, resistance, m->va_voltage, m->va_slope,
                   &table_min) == 0)
        return 0;
    cfmu_error(c, "[armature_resistance] %g Ohm makes va(x3) decrease (the table's own resistance is %g Ohm, "
               "its smallest slope %g V/A)", resistance, VA_RESISTANCE, table_min);
    return 1;
}

/* -- forces ------------------------------------------------------------------------------------ */
/* Fs(x1) [N] (Fig. 4); with external_spring 0, as the Python plant's zero polynomial (dynamics.py) */
static double spring_force(const struct CfmuModel *m, double x)
{
    if (m->external_spring || x < m->x0) return 0.0;
    return ((m->c3 * x + m->c2) * x + m->c1) * x + m->c0;
}

static double spring_stiffness(const struct CfmuModel *m, double x) /* dFs/dx1 [N/m] (35) */
{
    if (m->external_spring || x < m->x0) return 0.0;
    return (3.0 * m->c3 * x + 2.0 * m->c2) * x + m->c1;
}

static double friction_level(const struct CfmuModel *m, double x1) /* Fc(x1) [N] (36)-(37) */
{
    return x1 > m->x0 ? m->coulomb + m->load_slope * (x1 - m->x0) : m->coulomb;
}

/* Ff [N], regularized (friction.Friction.regularized): sat(F_net + (Fc/v_eps) x2, Fc) + b x2 */
static double friction_force(const struct CfmuModel *m, const double y[3], double load)
{
    double level = friction_level(m, y[0]);
    double s = (m->thrust_per_ampere * y[2] - spring_force(m, y[0]) - load) + level / m->v_eps * y[1];
    return (s > level ? level : s < -level ? -level : s) + m->viscous * y[1]; /* (36), (38) */
}

/* -- the state equations (5) and their Jacobian -------------------------------------------------- */
static void derivatives(struct CfmuModel *m, const double y[3], double u, double load, double dy[3])
{
    double x1 = y[0], x2 = y[1], x3 = y[2], dva;
    double fs = spring_force(m, x1);
    double level = friction_level(m, x1);
    double v = va(m, x3, &dva);
    double net = m->thrust_per_ampere * x3 - fs - load; /* driving force without friction */
    double damping = level / m->v_eps;                  /* stick damper Fc / v_eps [N.s/m] */
    double s = net + damping * x2;
    double mb = m->equivalent_mass;
    dy[0] = x2;                                                                      /* (5a) */
    if (s > level)                                      /* slip forward, Ff = Fc + b x2 (5b) */
        dy[1] = (net - level - m->viscous * x2) / mb;
    else if (s < -level)                                /* slip backward, Ff = -Fc + b x2 */
        dy[1] = (net + level - m->viscous * x2) / mb;
    else                                                /* stick: Ff = F_net + (Fc/v_eps + b) x2 */
        dy[1] = -(damping + m->viscous) * x2 / mb;
    dy[2] = (m->battery_voltage * u - m->emf_per_speed * x2 - v) / m->inductance;    /* (5c) */
    m->rhs_evaluations += 1.0;
}

/* in contact with a stop (stops.contact_rhs): x1, x2 frozen, (5c) with x2 = 0 */
static void contact_derivatives(struct CfmuModel *m, const double y[3], double u, double dy[3])
{
    double dva;
    double v = va(m, y[2], &dva);
    dy[0] = 0.0;
    dy[1] = 0.0;
    dy[2] = (m->battery_voltage * u - v) / m->inductance;
    m->rhs_evaluations += 1.0;
}

static void rhs(struct CfmuModel *m, int contact, const double y[3], double u, double load, double dy[3])
{
    if (contact)
        contact_derivatives(m, y, u, dy);
    else
        derivatives(m, y, u, load, dy);
}

/* (I/(h gamma) - J(y)), tridiagonal (J11 = J13 = J31 = 0, J12 = 1), factored by Thomas elimination */
typedef struct {
    double d1, d2, d3, l2, l3, j23;
    int contact; /* J = diag(0, 0, J33): k = (r1 / a, r2 / a, r3 / d3) (stops.contact_solver) */
} Factors;

/* 0 if a pivot is not positive (the step is then rejected and shortened), else 1 */
static int factor(const struct CfmuModel *m, const double y[3], double load, double a, Factors *f)
{
    double x1 = y[0], x2 = y[1], x3 = y[2], dva;
    double level, dlevel;
    if (x1 > m->x0) {
        level = m->coulomb + m->load_slope * (x1 - m->x0); /* (37) */
        dlevel = m->load_slope;
    } else {
        level = m->coulomb;
        dlevel = 0.0;
    }
    double mb = m->equivalent_mass;
    double net = m->thrust_per_ampere * x3 - spring_force(m, x1) - load;
    double damping = level / m->v_eps;
    double s = net + damping * x2;
    double j21, j22, j23;
    if (s > level) { /* slip forward: Ff = Fc(x1) + b x2 */
        j21 = -(spring_stiffness(m, x1) + dlevel) / mb;
        j22 = -m->viscous / mb;
        j23 = m->thrust_per_ampere / mb;
    } else if (s < -level) { /* slip backward: Ff = -Fc(x1) + b x2 */
        j21 = -(spring_stiffness(m, x1) - dlevel) / mb;
        j22 = -m->viscous / mb;
        j23 = m->thrust_per_ampere / mb;
    } else { /* stick: x2' = -(Fc(x1)/v_eps + b) x2 / m_bar */
        j21 = -(dlevel / m->v_eps * x2) / mb;
        j22 = -(damping + m->viscous) / mb;
        j23 = 0.0;
    }
    double j32 = -m->emf_per_speed / m->inductance;
    (void)va(m, y[2], &dva);
    double j33 = -dva / m->inductance;
    /* M = [[a, -1, 0], [-j21, a - j22, -j23], [0, -j32, a - j33]] */
    f->d1 = a;
    f->l2 = -j21 / f->d1;
    f->d2 = (a - j22) + f->l2;
    if (!(f->d2 > 0.0)) return 0;
    f->l3 = -j32 / f->d2;
    f->d3 = (a - j33) - f->l3 * (-j23);
    if (!(f->d3 > 0.0)) return 0;
    f->j23 = j23;
    f->contact = 0;
    return 1;
}

static int contact_factor(const struct CfmuModel *m, const double y[3], double a, Factors *f)
{
    double dva;
    (void)va(m, y[2], &dva);
    f->d1 = a;
    f->d3 = a + dva / m->inductance;
    if (!(f->d3 > 0.0)) return 0;
    f->contact = 1;
    return 1;
}

static void solve(const Factors *f, const double r[3], double k[3])
{
    if (f->contact) {
        k[0] = r[0] / f->d1;
        k[1] = r[1] / f->d1;
        k[2] = r[2] / f->d3;
        return;
    }
    double z1 = r[0];
    double z2 = r[1] - f->l2 * z1;
    double z3 = r[2] - f->l3 * z2;
    k[2] = z3 / f->d3;
    k[1] = (z2 + f->j23 * k[2]) / f->d2;
    k[0] = (z1 + k[1]) / f->d1;
}

/* The fraction of a step at which the cubic Hermite interpolant of one component reaches `target`
 * (rodas.crossing_fraction: 60 bisections, the same operations) */
static double crossing_fraction(double a, double da, double b, double db, double target, double step)
{
    double pa = a - target, pb = b - target;
    double ha = step * da, hb = step * db;
    double lo = 0.0, hi = 1.0;
    for (int k = 0; k < 60; k++) {
        double mid = 0.5 * (lo + hi);
        double s2 = mid * mid;
        double s3 = s2 * mid;
        double g = (2.0 * s3 - 3.0 * s2 + 1.0) * pa + (s3 - 2.0 * s2 + mid) * ha + (3.0 * s2 - 2.0 * s3) * pb +
                   (s3 - s2) * hb;
        if ((g > 0.0) == (pa > 0.0))
            lo = mid;
        else
            hi = mid;
    }
    return hi;
}

/* -- Rodas3 with step control over one span (rodas.Rodas3.integrate_bounded) ----------------------- */
/* Free (contact 0) or in contact with a stop; stops at y[index] reaching lower or upper: *reached
 * the time reached [s] from the start, *hit 0 (span completed), +1 (upper), -1 (lower). */
static int integrate(CfmuInstance *c, int contact, double u, double load, double span, int index, double lower,
                     double upper, double *reached, int *hit)
{
    struct CfmuModel *m = c->m;
    double y[3] = {m->y[0], m->y[1], m->y[2]};
    double f0[3], f3[3], f4[3], f_new[3], k1[3], k2[3], k3[3], k4[3], r[3], y3[3], y4[3], y_new[3];
    double h = m->next_step > 0.0 ? m->next_step : (FIRST_STEP < span ? FIRST_STEP : span);
    double t = 0.0;
    double min_step = 1e-14 * span + 1e-15;
    *reached = 0.0;
    *hit = 0;
    if (span <= 0.0) return 0;
    rhs(m, contact, y, u, load, f0);
    for (;;) {
        double remaining = span - t;
        int last = h >= remaining * (1.0 - 1e-12);
        double step = last ? remaining : h;
        double err;
        Factors f;
        m->jacobian_evaluations += 1.0;
        if (!(contact ? contact_factor(m, y, 1.0 / (GAMMA * step), &f) : factor(m, y, load, 1.0 / (GAMMA * step), &f))) {
            err = HUGE_VAL;
        } else {
            double ih = 1.0 / step;
            solve(&f, f0, k1);
            for (int i = 0; i < 3; i++) r[i] = f0[i] + C21 * ih * k1[i];
            solve(&f, r, k2);
            for (int i = 0; i < 3; i++) y3[i] = y[i] + A31 * k1[i];
            rhs(m, contact, y3, u, load, f3);
            for (int i = 0; i < 3; i++) r[i] = f3[i] + ih * (C31 * k1[i] + C32 * k2[i]);
            solve(&f, r, k3);
            for (int i = 0; i < 3; i++) y4[i] = y[i] + A41 * k1[i] + A43 * k3[i];
            rhs(m, contact, y4, u, load, f4);
            for (int i = 0; i < 3; i++) r[i] = f4[i] + ih * (C41 * k1[i] + C42 * k2[i] + C43 * k3[i]);
            solve(&f, r, k4);
            err = 0.0;
            for (int i = 0; i < 3; i++) {
                double a = fabs(y[i]), b;
                y_new[i] = y4[i] + k4[i];
                b = fabs(y_new[i]);
                double e = fabs(k4[i]) / (m->atol[i] + m->rtol * (b > a ? b : a));
                if (e > err || isnan(e)) err = e;
            }
            if (isnan(err)) err = HUGE_VAL; /* a non-finite trial state: reject, shorten */
        }
        if (err <= 1.0) {
            double factor_ = err == 0.0 ? MAX_FACTOR : SAFETY * pow(err, -1.0 / 3.0);
            int side = 0;
            double xe = y_new[index];
            if (xe > upper || xe < lower) { /* the step crossed a bound: land on it (event) */
                side = xe > upper ? 1 : -1;
                double bound = side > 0 ? upper : lower;
                double tol = m->atol[index];
                if (side * (xe - bound) > tol) { /* beyond the tolerance: cut the step, retry */
                    rhs(m, contact, y_new, u, load, f_new);
                    m->rejected += 1.0;
                    h = step * crossing_fraction(y[index], f0[index], xe, f_new[index], bound + 0.5 * side * tol,
                                                 step);
                    if (h < min_step) {
                        cfmu_error(c, "step size %.3g s below the minimum at t+%.6g s (locating a bound of y[%d])",
                                   h, t, index);
                        return 1;
                    }
                    continue;
                }
                y_new[index] = bound;
                last = 1;
            }
            m->steps += 1.0;
            t = last && !side ? span : t + step;
            for (int i = 0; i < 3; i++) y[i] = y_new[i];
            if (err != 0.0) {
                if (!(factor_ > MIN_FACTOR)) factor_ = MIN_FACTOR;
                if (MAX_FACTOR < factor_) factor_ = MAX_FACTOR;
            }
            if (!last || step >= h * (1.0 - 1e-12)) h = step * factor_;
            if (last) {
                m->next_step = h;
                for (int i = 0; i < 3; i++) m->y[i] = y[i];
                *reached = t;
                *hit = side;
                return 0;
            }
            rhs(m, contact, y, u, load, f0);
        } else {
            double factor_ = MIN_FACTOR;
            m->rejected += 1.0;
            if (err != HUGE_VAL) {
                double g = SAFETY * pow(err, -1.0 / 3.0);
                if (g > MIN_FACTOR) factor_ = g;
            }
            h = step * factor_;
            if (h < min_step) {
                cfmu_error(c, "step size %.3g s below the minimum at t+%.6g s", h, t);
                return 1;
            }
        }
    }
}

/* -- end stops (stops.py) ------------------------------------------------------------------------ */
#define MAX_STOP_EVENTS 1000 /* per communication step: more means the contact logic chatters (a bug) */

static double driving_force(const struct CfmuModel *m, double x1, double x3, double load) /* F [N], (5b) */
{
    return m->thrust_per_ampere * x3 - spring_force(m, x1) - load;
}

static int pushes_into(const struct CfmuModel *m, int side, double x1, double x3, double load)
{
    return side * driving_force(m, x1, x3, load) > 0.0;
}

/* contact as the inputs now are (ActuatorPlant._settle) */
static void settle(struct CfmuModel *m, double load)
{
    if (m->contact && !pushes_into(m, m->contact, m->y[0], m->y[2], load)) {
        m->contact = 0;
    } else if (!m->contact && m->y[1] == 0.0) {
        int side = m->y[0] == m->stop_upper ? 1 : m->y[0] == m->stop_lower ? -1 : 0;
        if (side && pushes_into(m, side, m->y[0], m->y[2], load)) m->contact = side;
    }
}

/* one communication step, free or in contact, the stops as events (ActuatorPlant._advance_regularized) */
static int advance(CfmuInstance *c, double u, double load, double span)
{
    struct CfmuModel *m = c->m;
    double t = 0.0;
    if (m->contact || m->y[1] == 0.0) settle(m, load);
    for (int k = 0; k < MAX_STOP_EVENTS; k++) {
        int side = m->contact, hit;
        double dt;
        if (!side) {
            if (integrate(c, 0, u, load, span - t, 0, m->stop_lower, m->stop_upper, &dt, &hit) != 0) return 1;
        } else { /* in contact: the event is the current crossing the release current */
            double i_release = (spring_force(m, m->y[0]) + load) / m->thrust_per_ampere;
            if (integrate(c, 1, u, load, span - t, 2, side > 0 ? i_release : -HUGE_VAL,
                          side > 0 ? HUGE_VAL : i_release, &dt, &hit) != 0)
                return 1;
        }
        if (!hit) return 0;
        t += dt;
        if (!side) { /* reached a stop: the impact law (stops.impact) */
            double v = m->y[1];
            m->y[0] = hit > 0 ? m->stop_upper : m->stop_lower;
            if (m->restitution > 0.0 && fabs(v) >= m->rest_speed) {
                m->y[1] = -m->restitution * v;
            } else {
                m->y[1] = 0.0;
                m->contact = pushes_into(m, hit, m->y[0], m->y[2], load) ? hit : 0;
            }
        } else { /* the driving force pulls away: free, at rest at the stop */
            m->y[1] = 0.0;
            m->contact = 0;
        }
    }
    cfmu_error(c, "more than %d end-stop events in one step", MAX_STOP_EVENTS);
    return 1;
}

/* F_stop [N], positive towards larger positions: -F while resting on a stop and pushed into it */
static double stop_force(const struct CfmuModel *m, double load)
{
    if (m->contact && pushes_into(m, m->contact, m->y[0], m->y[2], load))
        return -driving_force(m, m->y[0], m->y[2], load);
    return 0.0;
}

/* Ff [N] as output: 0 while resting on a stop (the stop takes the driving force, ActuatorPlant) */
static double output_friction(const struct CfmuModel *m, double load)
{
    return m->contact ? 0.0 : friction_force(m, m->y, load);
}

/* -- outputs ------------------------------------------------------------------------------------- */
static void set_outputs(CfmuInstance *c)
{
    const struct CfmuModel *m = c->m;
    c->v[VR_stop_force_N] = stop_force(m, c->v[VR_load_force_N]);
    c->v[VR_pos_mm] = m->y[0] * 1000.0;
    c->v[VR_speed_mm_s] = m->y[1] * 1000.0;
    c->v[VR_current_A] = m->y[2];
    c->v[VR_spring_force_N] = spring_force(m, m->y[0]);
    c->v[VR_friction_force_N] = output_friction(m, c->v[VR_load_force_N]);
    c->v[VR_solver_steps] = m->steps;
    c->v[VR_solver_rejected] = m->rejected;
    c->v[VR_rhs_evaluations] = m->rhs_evaluations;
}

/* -- setup --------------------------------------------------------------------------------------- */
/* The spring contact point as spring.SpringLoad.from_coefficients defines it (spring_root.h). The
 * shipped coefficients' x0 is the constant SPRING_X0 (numpy's, as the Python plant has it); other
 * coefficients (a host changed them) are solved by spring_rising_root. */
static int contact_point(CfmuInstance *c, double *x0)
{
    const double *v = c->v; /* the unscaled polynomial: spring_scale leaves x0 (spring.SpringLoad.from_parameters) */
    double c0 = v[VR_spring_c0], c1 = v[VR_spring_c1], c2 = v[VR_spring_c2], c3 = v[VR_spring_c3];
    if (c0 == CFMU_VARIABLES[VR_spring_c0].start && c1 == CFMU_VARIABLES[VR_spring_c1].start &&
        c2 == CFMU_VARIABLES[VR_spring_c2].start && c3 == CFMU_VARIABLES[VR_spring_c3].start) {
        *x0 = SPRING_X0;
        return 0;
    }
    if (spring_rising_root(c0, c1, c2, c3, SPRING_X0_MAX, x0) == 0) return 0;
    cfmu_error(c, "[spring_c0..spring_c3] spring polynomial has no contact point (rising root) within 0..%g mm",
               SPRING_X0_MAX * 1000.0);
    return 1;
}

/* Fs >= 0 from x0 to the upper stop (parameters._check_spring, SpringLoad.lowest_beyond_contact): at
 * the stop and at the polynomial's turning points inside; the polynomial itself, with or without
 * external_spring (the data are wrong either way). */
static int spring_check(CfmuInstance *c)
{
    const struct CfmuModel *m = c->m;
    const double cf[4] = {m->c0, m->c1, m->c2, m->c3};
    double upper = m->stop_upper, points[3] = {upper, upper, upper};
    int n = 1;
    if (!(upper > m->x0)) return 0;
    double a = 3.0 * m->c3, b = 2.0 * m->c2, cc = m->c1;
    if (a != 0.0) {
        double disc = b * b - 4.0 * a * cc;
        if (disc >= 0.0) {
            double q = -0.5 * (b + (b >= 0.0 ? sqrt(disc) : -sqrt(disc)));
            points[n++] = q / a;
            if (q != 0.0) points[n++] = cc / q;
        }
    } else if (b != 0.0) {
        points[n++] = -cc / b;
    }
    double x_low = upper, fs_low = spring_cubic(cf, upper);
    for (int k = 1; k < n; k++) {
        double x = points[k];
        if (!(m->x0 < x && x < upper)) continue;
        double fs = spring_cubic(cf, x);
        if (fs < fs_low) {
            x_low = x;
            fs_low = fs;
        }
    }
    if (fs_low < 0.0) {
        cfmu_error(c, "[spring_c0..spring_c3] spring load Fs turns negative within the stroke (%.4g N at %.4g mm, "
                   "upper end stop at %.4g mm)", fs_low, x_low * 1e3, upper * 1e3);
        return 1;
    }
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    struct CfmuModel *m = c->m;
    const double *v = c->v;
    for (size_t k = 0; k < POSITIVE_VR_N; k++) { /* the rest is >= 0 by the variables' min */
        int vr = (int)POSITIVE_VR[k];
        if (!(v[vr] > 0.0)) {
            cfmu_error(c, "parameter %s must be > 0, got %g", CFMU_VARIABLES[vr].name, v[vr]);
            return 1;
        }
    }
    double lead_ratio = 2.0 * M_PI / v[VR_screw_lead];                               /* rad/m */
    m->thrust_per_ampere = lead_ratio * v[VR_torque_constant];                       /* (2 pi/h) Kt */
    m->emf_per_speed = lead_ratio * v[VR_back_emf_constant];                         /* (2 pi/h) Kv */
    m->equivalent_mass = v[VR_mass] + pow(lead_ratio, 2.0) * v[VR_rotor_inertia];    /* (6a) */
    m->battery_voltage = v[VR_battery_voltage];
    m->inductance = v[VR_inductance];
    m->c0 = v[VR_spring_scale] * v[VR_spring_c0]; /* Fs times spring_scale, x0 unchanged */
    m->c1 = v[VR_spring_scale] * v[VR_spring_c1];
    m->c2 = v[VR_spring_scale] * v[VR_spring_c2];
    m->c3 = v[VR_spring_scale] * v[VR_spring_c3];
    if (contact_point(c, &m->x0) != 0) return 1; /* kept with external_spring: friction (37) uses it */
    m->external_spring = v[VR_external_spring] != 0.0;
    m->coulomb = v[VR_coulomb_friction] + lead_ratio * v[VR_motor_friction_torque]; /* (6b) */
    m->load_slope = v[VR_load_friction_slope];
    m->viscous = v[VR_viscous_friction];
    m->v_eps = v[VR_friction_velocity_scale];
    if (winding_map(c, v[VR_armature_resistance]) != 0) return 1;
    m->rtol = v[VR_rtol];
    m->atol[0] = v[VR_atol_position];
    m->atol[1] = v[VR_atol_velocity];
    m->atol[2] = v[VR_atol_current];
    m->stop_lower = v[VR_stop_lower_position];
    m->stop_upper = v[VR_stop_upper_position];
    m->restitution = v[VR_stop_restitution];
    m->rest_speed = v[VR_stop_rest_speed];
    if (!(m->stop_lower < m->stop_upper)) {
        cfmu_error(c, "[stop_lower_position] must be below [stop_upper_position], got %g >= %g m", m->stop_lower,
                   m->stop_upper);
        return 1;
    }
    if (!(m->restitution <= 1.0)) {
        cfmu_error(c, "[stop_restitution] must be <= 1, got %g", m->restitution);
        return 1;
    }
    if (spring_check(c) != 0) return 1;
    m->y[0] = v[VR_pos_start_mm] / 1000.0;
    m->y[1] = 0.0;
    m->y[2] = v[VR_current_start_A];
    if (!(m->stop_lower <= m->y[0] && m->y[0] <= m->stop_upper)) {
        cfmu_error(c, "initial position pos_start_mm = %g mm outside the end stops [%g, %g] mm", v[VR_pos_start_mm],
                   m->stop_lower * 1000.0, m->stop_upper * 1000.0);
        return 1;
    }
    m->contact = 0;
    settle(m, v[VR_load_force_N]);
    m->next_step = 0.0;
    m->steps = m->rejected = m->rhs_evaluations = m->jacobian_evaluations = 0.0;
    set_outputs(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    /* friction_force_N depends on load_force_N directly while sticking (it holds the net force),
     * stop_force_N while resting on a stop (it balances it) */
    c->v[VR_friction_force_N] = output_friction(c->m, c->v[VR_load_force_N]);
    c->v[VR_stop_force_N] = stop_force(c->m, c->v[VR_load_force_N]);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    double u = c->v[VR_duty_percent] / 100.0;
    double load = c->v[VR_load_force_N];
    u = u < -1.0 ? -1.0 : u > 1.0 ? 1.0 : u; /* the bridge's range (plant.clip_duty) */
    if (advance(c, u, load, h) != 0) return 1;
    if (!(isfinite(c->m->y[0]) && isfinite(c->m->y[1]) && isfinite(c->m->y[2]))) {
        cfmu_error(c, "state became non-finite at t=%.6g s: (%g, %g, %g)", t + h, c->m->y[0], c->m->y[1],
                   c->m->y[2]);
        return 1;
    }
    set_outputs(c);
    return 0;
}
