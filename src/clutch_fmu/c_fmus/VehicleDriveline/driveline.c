/*
 * VehicleDriveline: the vehicle the clutch actuator drives (a stand-in for a model from another tool).
 *
 * Engine, dry single-plate clutch, gearbox with final drive, longitudinal vehicle. SI inside; only the
 * input clutch_position_mm is in millimetres (x = 1e-3 clutch_position_mm). Every number comes from
 * the parameters c->v[VR_...] (start values: models/driveline.toml) or from model_variables.h
 * (torque map, gear ratios, the actuator's diaphragm spring polynomial and contact point x0).
 *
 * Engine (speed w_e, inertia J_e):
 *     T_full(w)  full-load torque, linear in the table TORQUE_MAP_SPEED/TORQUE_MAP_TORQUE, held at the ends
 *     T_drag(w) = -(drag_torque + drag_coefficient w)                     friction and pumping
 *     T_e = th T_full(w_e) + (1 - th) T_drag(w_e),   th = clamp(throttle + g, 0, 1)
 *     idle governor g = kp max(e, 0) + z,  e = (w_idle - w_e) / w_idle,  z' = ki e, z in [0, 1];
 *     anti-windup by clamping: z stops when th saturates at 1 with e > 0, or at z = 0 with e < 0.
 *     z starts at the throttle that holds idle speed, th_idle = -T_drag / (T_full - T_drag) at w_idle.
 *     Stall: when w_e falls below stall_speed the engine is stalled for the rest of the run (latched):
 *     T_e = T_drag(w_e) (no combustion) until w_e reaches 0; from then on it is held at 0 (stopped).
 * Clutch (release-bearing position x, spring contact point x0 < x_kiss):
 *     F_clamp = F0 for x <= x0,  F0 (1 - S(s)) for x0 < x < x_kiss,  0 for x >= x_kiss,
 *         s = (x - x0) / (x_kiss - x0),  S(s) = 3 s^2 - 2 s^3 (C1 smoothstep)
 *     T_cap = 2 mu r F_clamp (two faces, output clutch_capacity), T_cap,s = 2 mu_s r F_clamp (mu_s >= mu)
 *     release_force = Fs(x) = c3 x^3 + c2 x^2 + c1 x + c0 for x >= x0, 0 below (the actuator's spring)
 *     slipping: T_c = T_cap dir, dir = sign(slip) (kept as state so that slip = 0 at break-away works)
 *     locked:   T_c from the locked equations; holds while |T_c| <= T_cap,s and T_cap > 0.
 *     slip = w_e - w_in. Lock when slip reaches 0 (the crossing is located by bisection of the RK4
 *     step, the speeds are set equal there) and |T_c,locked| <= T_cap,s; otherwise it slips on with
 *     dir = sign(T_c,locked). A locked clutch breaks away when |T_c| exceeds T_cap,s (located alike).
 * Gearbox and final drive (gear k, G = i_k i_f / r_w [1/m], eta = eta_g eta_f; neutral: G = 0):
 *     w_in = G v; the input side (disc, shaft, gears) has inertia J_in, T_gb = T_in - J_in w_in' is the
 *     gearbox input torque; wheel force F_w = G eta^s T_gb, s = +1 when power flows to the wheels
 *     (T_gb w_in >= 0), s = -1 when it flows back; loss P_loss = T_gb w_in - F_w v = (1 - eta)|P|.
 *     In neutral the input shaft spins on its own: J_in w_in' = T_c.
 *     A gear change synchronizes the input shaft with the wheels conserving the momentum referred to
 *     the wheels, (M + J_in G^2) v+ = M v + J_in G w_in; the kinetic energy lost counts as driveline loss.
 * Vehicle (speed v, equivalent mass M = m + J_w / r_w^2):
 *     M v' = F_w - F_res,  F_res = m g (c_r cos(grade) tanh(v / v_eps) + sin(grade)) + rho/2 c_d A v |v|
 *     Sign of the rolling resistance regularized by tanh (v_eps, a parameter): no resistance at rest.
 *     Solved with T_gb eliminated (T_in, J: T_c, J_in slipping; T_e, J_e + J_in locked):
 *         v' = (G eta^s T_in - F_res) / (M + J G^2 eta^s),  sign(T_gb) = sign(T_in M + J G F_res)
 *     slipping: J_e w_e' = T_e - T_c; locked: w_e = w_in, T_c = T_e - J_e w_e'.
 *     A stopped engine with the clutch locked holds the input shaft (in gear: the vehicle) at rest with
 *     T_c = F_res / (G eta).
 * Energies since initialization, integrated with the same RK4 stages as the state, so that
 *     engine_work = (kinetic_energy - kinetic_energy(0)) + clutch_heat + driveline_loss + resistance_work
 * up to the truncation error: engine_work = int T_e w_e, clutch_heat = int T_c slip (= |T_c slip|,
 * dir = sign(slip)), driveline_loss = int P_loss (+ synchronization), resistance_work = int F_res v,
 * kinetic_energy = J_e w_e^2 / 2 + J_in w_in^2 / 2 + M v^2 / 2.
 *
 * Integration: each communication step is split into n equal substeps <= internal_step, each a
 * classical RK4 step with the mode (locked, dir, stalled, stopped) fixed. When a substep ends past an
 * event (slip crossing zero, break-away, stall, engine stop), the event's time is found by bisection of
 * the substep length, the state moves to just past it, the mode is decided again there and the rest
 * of the substep is integrated in the new mode. Inputs are held over the communication step; a new
 * input acts at the start of the next step (outputs read before it show the effect already).
 */
#include <math.h>
#include <string.h>

#include "cfmu.h"

enum { W_E, W_IN, VEL, GOV, E_ENGINE, E_HEAT, E_LOSS, E_RESIST, N_Y };

struct CfmuModel {
    double y[N_Y]; /* engine speed, input shaft speed [rad/s], vehicle speed [m/s], governor z [1],
                      engine work, clutch heat, driveline loss, resistance work [J] */
    int gear;      /* the gear the state belongs to (0 neutral) */
    int locked;    /* clutch stuck */
    int dir;       /* slip direction while slipping: +1 engine faster, -1 slower, 0 none */
    int stalled;   /* latched */
    int stopped;   /* stalled engine at rest, held there */
};
CFMU_MODEL_SIZE

#define MAX_EVENTS 32 /* per substep: a guard, events are rare */

typedef struct {
    double je, jin, idle, stall, d0, d1, kp, ki, mu, mus, r, f0, kiss, eta, i_f, mass, rw, m_eq, cr,
        veps, cda, rho, grade, grav, dt_max;
} Par;

typedef struct {
    double throttle; /* 1 */
    double x;        /* m, release-bearing position */
    int gear;
    double cap, cap_s; /* N.m: dynamic and static capacity at x */
} Input;

static void load(const CfmuInstance *c, Par *p, Input *u)
{
    const double *v = c->v;
    double f_clamp, x, s;
    p->je = v[VR_engine_inertia];
    p->jin = v[VR_input_inertia];
    p->idle = v[VR_idle_speed];
    p->stall = v[VR_stall_speed];
    p->d0 = v[VR_engine_drag_torque];
    p->d1 = v[VR_engine_drag_coefficient];
    p->kp = v[VR_governor_proportional_gain];
    p->ki = v[VR_governor_integral_gain];
    p->mu = v[VR_clutch_friction_coefficient];
    p->mus = v[VR_clutch_static_friction_coefficient];
    p->r = v[VR_clutch_mean_radius];
    p->f0 = v[VR_clutch_clamp_force];
    p->kiss = v[VR_kiss_point];
    p->eta = v[VR_gearbox_efficiency] * v[VR_final_drive_efficiency];
    p->i_f = v[VR_final_drive_ratio];
    p->mass = v[VR_vehicle_mass];
    p->rw = v[VR_wheel_radius];
    p->m_eq = p->mass + v[VR_wheel_inertia] / (p->rw * p->rw); /* M = m + J_w / r_w^2 */
    p->cr = v[VR_rolling_resistance];
    p->veps = v[VR_rolling_speed_scale];
    p->cda = v[VR_drag_area];
    p->rho = v[VR_air_density];
    p->grade = v[VR_road_grade];
    p->grav = v[VR_gravity];
    p->dt_max = v[VR_internal_step];

    u->throttle = v[VR_throttle];
    u->x = 1e-3 * v[VR_clutch_position_mm]; /* mm -> m */
    u->gear = (int)v[VR_gear];
    x = u->x;
    /* clamp force: F0 up to the contact point, C1 smoothstep down to 0 at the kiss point */
    if (x <= SPRING_X0) {
        f_clamp = p->f0;
    } else if (x >= p->kiss) {
        f_clamp = 0.0;
    } else {
        s = (x - SPRING_X0) / (p->kiss - SPRING_X0);
        f_clamp = p->f0 * (1.0 - s * s * (3.0 - 2.0 * s));
    }
    u->cap = 2.0 * p->mu * p->r * f_clamp;   /* two friction faces */
    u->cap_s = 2.0 * p->mus * p->r * f_clamp;
}

/* G = i_k i_f / r_w [1/m]: input shaft speed per vehicle speed; 0 in neutral */
static double gear_factor(const Par *p, int gear)
{
    return gear >= 1 && gear <= GEAR_RATIOS_N ? GEAR_RATIOS[gear - 1] * p->i_f / p->rw : 0.0;
}

/* Fs(x) [N]: the diaphragm spring on the release bearing, 0 below the contact point x0 */
static double release_force(double x)
{
    if (x < SPRING_X0) return 0.0;
    return ((SPRING_C3 * x + SPRING_C2) * x + SPRING_C1) * x + SPRING_C0;
}

/* full-load torque [N.m]: linear in the map, held constant outside it */
_Static_assert(TORQUE_MAP_SPEED_N == TORQUE_MAP_TORQUE_N, "torque map: one torque per speed");
static double full_load(double w)
{
    const double *ws = TORQUE_MAP_SPEED, *ts = TORQUE_MAP_TORQUE;
    int k = 1;
    if (w <= ws[0]) return ts[0];
    if (w >= ws[TORQUE_MAP_SPEED_N - 1]) return ts[TORQUE_MAP_SPEED_N - 1];
    while (ws[k] < w) k++;
    return ts[k - 1] + (ts[k] - ts[k - 1]) * (w - ws[k - 1]) / (ws[k] - ws[k - 1]);
}

/* closed-throttle drag torque [N.m], negative */
static double drag(const Par *p, double w) { return -(p->d0 + p->d1 * w); }

/* engine torque [N.m] at speed w with governor state z; *dz: the governor's z' */
static double engine_torque(const Par *p, const Input *u, const CfmuModel *m, double w, double z, double *dz)
{
    double e, raw, th;
    *dz = 0.0;
    if (m->stopped) return 0.0;
    if (m->stalled) return drag(p, w); /* no combustion */
    e = (p->idle - w) / p->idle;         /* relative speed error, > 0 below idle */
    raw = u->throttle + p->kp * fmax(e, 0.0) + fmax(z, 0.0);
    th = fmin(fmax(raw, 0.0), 1.0);
    if (!((raw >= 1.0 && e > 0.0) || (z <= 0.0 && e < 0.0))) *dz = p->ki * e; /* clamping anti-windup */
    return th * full_load(w) + (1.0 - th) * drag(p, w);
}

/* rolling (tanh-regularized sign), grade and aerodynamic resistance [N] */
static double resistance(const Par *p, double v)
{
    return p->mass * p->grav * (p->cr * cos(p->grade) * tanh(v / p->veps) + sin(p->grade)) +
           0.5 * p->rho * p->cda * v * fabs(v);
}

/* Torque t_in on an input-side group of inertia j (at speed w_in) driving the vehicle through gear
 * factor G: the vehicle's acceleration v' [m/s2]; *loss the efficiency loss [W] (>= 0). */
static double drive(const Par *p, double G, double t_in, double j, double w_in, double f_res, double *loss)
{
    double n = t_in * p->m_eq + j * G * f_res;              /* sign of the gearbox input torque T_gb */
    double es = n * w_in < 0.0 ? 1.0 / p->eta : p->eta;     /* eta^s: power to the wheels, or back */
    double a = (G * es * t_in - f_res) / (p->m_eq + j * G * G * es);
    double t_gb = t_in - j * G * a;
    *loss = t_gb * w_in * (1.0 - es);                       /* T_gb w_in - F_w v */
    return a;
}

/* engine and input shaft speeds of state y in mode m (locked: one speed; stopped: w_e = 0) */
static void speeds(const Par *p, const CfmuModel *m, const double y[], double *w_e, double *w_in)
{
    double G = gear_factor(p, m->gear);
    if (m->stopped && m->locked) {
        *w_e = *w_in = 0.0;
        return;
    }
    *w_in = G > 0.0 ? G * y[VEL] : (m->locked ? y[W_E] : y[W_IN]);
    *w_e = m->stopped ? 0.0 : (m->locked ? *w_in : y[W_E]);
}

/* The state equations in mode m: dy = y', returns the clutch torque T_c [N.m]. */
static double rates(const Par *p, const Input *u, const CfmuModel *m, const double y[], double dy[])
{
    double G = gear_factor(p, m->gear), v = y[VEL], f_res = resistance(p, v), loss = 0.0;
    double w_e, w_in, te, tc, dz, dw;
    speeds(p, m, y, &w_e, &w_in);
    te = engine_torque(p, u, m, w_e, y[GOV], &dz);
    memset(dy, 0, N_Y * sizeof dy[0]);
    dy[GOV] = dz;
    if (m->locked && m->stopped) {
        /* engine held at rest, clutch stuck: the input shaft (in gear: the vehicle) is held too */
        tc = G > 0.0 ? f_res / (G * p->eta) : 0.0;
        dy[VEL] = G > 0.0 ? 0.0 : -f_res / p->m_eq;
    } else if (m->locked) {
        /* engine and input side as one inertia J_e + J_in: T_c = T_e - J_e w' */
        double j = p->je + p->jin;
        if (G > 0.0) {
            dy[VEL] = drive(p, G, te, j, w_in, f_res, &loss);
            dw = G * dy[VEL];
        } else {
            dw = te / j;
            dy[VEL] = -f_res / p->m_eq;
        }
        tc = te - p->je * dw;
        dy[W_E] = dy[W_IN] = dw;
    } else {
        /* slipping: T_c = T_cap sign(slip); J_e w_e' = T_e - T_c (0 when the engine is stopped) */
        tc = u->cap * m->dir + 0.0;
        dy[W_E] = m->stopped ? 0.0 : (te - tc) / p->je;
        if (G > 0.0) {
            dy[VEL] = drive(p, G, tc, p->jin, w_in, f_res, &loss);
            dy[W_IN] = G * dy[VEL];
        } else {
            dy[W_IN] = tc / p->jin;
            dy[VEL] = -f_res / p->m_eq;
        }
    }
    dy[E_ENGINE] = te * w_e;        /* net of drag */
    dy[E_HEAT] = tc * (w_e - w_in); /* = |T_c slip|; 0 when locked */
    dy[E_LOSS] = loss;
    dy[E_RESIST] = f_res * v;
    return tc;
}

/* the constraints of mode m on y: w_in = G v in gear, one speed when locked, w_e = 0 when stopped */
static void project(const Par *p, const CfmuModel *m, double y[])
{
    double G = gear_factor(p, m->gear);
    if (G > 0.0) y[W_IN] = G * y[VEL];
    if (m->stopped) {
        y[W_E] = 0.0;
        if (m->locked) {
            y[W_IN] = 0.0;
            if (G > 0.0) y[VEL] = 0.0;
        }
    } else if (m->locked) {
        if (G > 0.0) y[W_E] = y[W_IN];
        else y[W_IN] = y[W_E];
    }
    y[GOV] = fmin(fmax(y[GOV], 0.0), 1.0);
}

/* one classical RK4 step of length h from y0 in mode m, projected */
static void rk4(const Par *p, const Input *u, const CfmuModel *m, const double y0[], double h, double out[])
{
    double k1[N_Y], k2[N_Y], k3[N_Y], k4[N_Y], yt[N_Y];
    int i;
    rates(p, u, m, y0, k1);
    for (i = 0; i < N_Y; i++) yt[i] = y0[i] + 0.5 * h * k1[i];
    rates(p, u, m, yt, k2);
    for (i = 0; i < N_Y; i++) yt[i] = y0[i] + 0.5 * h * k2[i];
    rates(p, u, m, yt, k3);
    for (i = 0; i < N_Y; i++) yt[i] = y0[i] + h * k3[i];
    rates(p, u, m, yt, k4);
    for (i = 0; i < N_Y; i++) out[i] = y0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    project(p, m, out);
}

static int sign(double x) { return (x > 0.0) - (x < 0.0); }

static double kinetic_energy(const Par *p, const CfmuModel *m)
{
    double w_e, w_in;
    speeds(p, m, m->y, &w_e, &w_in);
    return 0.5 * (p->je * w_e * w_e + p->jin * w_in * w_in + p->m_eq * m->y[VEL] * m->y[VEL]);
}

/* Decide the clutch mode from the state and the capacity now: no capacity, no lock; a locked clutch
 * holds while its torque is within the static capacity; at zero slip it locks if it can hold. */
static void decide(CfmuInstance *c, const Par *p, const Input *u, CfmuModel *m)
{
    double w_e, w_in, dy[N_Y], tc;
    speeds(p, m, m->y, &w_e, &w_in);
    if (!(u->cap > 0.0)) {
        if (m->locked) cfmu_info(c, "step from t = %.9g s: clutch unlocked (no capacity)", c->time);
        m->locked = 0;
        m->dir = sign(w_e - w_in);
        return;
    }
    if (!m->locked && w_e != w_in) {
        m->dir = sign(w_e - w_in);
        return;
    }
    int was_locked = m->locked;
    m->locked = 1;
    tc = rates(p, u, m, m->y, dy); /* the torque that keeps both sides together */
    if (fabs(tc) > u->cap_s) {
        m->locked = 0;
        m->dir = sign(tc);
        if (was_locked)
            cfmu_info(c, "step from t = %.9g s: clutch breaks away, |%g| > %g N.m", c->time, tc, u->cap_s);
    } else if (!was_locked) {
        cfmu_info(c, "step from t = %.9g s: clutch locks at %g rad/s, %g N.m", c->time, w_e, tc);
    }
    project(p, m, m->y);
}

/* a new gear: unlock, synchronize the input shaft with the wheels (momentum at the wheels) */
static void apply_gear(CfmuInstance *c, const Par *p, const Input *u, CfmuModel *m)
{
    double G = gear_factor(p, u->gear), ke = kinetic_energy(p, m);
    if (u->gear == m->gear) return;
    m->locked = 0;
    if (G > 0.0) {
        double v = (p->m_eq * m->y[VEL] + p->jin * G * m->y[W_IN]) / (p->m_eq + p->jin * G * G);
        m->y[VEL] = v;
        m->y[W_IN] = G * v;
    }
    m->gear = u->gear;
    project(p, m, m->y);
    m->y[E_LOSS] += ke - kinetic_energy(p, m); /* synchronizer loss, >= 0 */
    decide(c, p, u, m);
}

/* has an event happened at y, relative to the mode m holding since the substep started? */
static int event(const Par *p, const Input *u, const CfmuModel *m, const double y[])
{
    double w_e, w_in, dy[N_Y];
    speeds(p, m, y, &w_e, &w_in);
    if (!m->stalled && w_e < p->stall) return 1;                       /* stall */
    if (m->stalled && !m->stopped && w_e < 0.0) return 1;              /* engine comes to rest */
    if (!m->locked) return u->cap > 0.0 && m->dir * (w_e - w_in) < 0.0; /* slip crosses zero */
    return fabs(rates(p, u, m, y, dy)) > u->cap_s;                     /* break-away */
}

/* the mode change at an event: latch the stall, stop the engine, land the slip on zero, decide */
static void transition(CfmuInstance *c, const Par *p, const Input *u, CfmuModel *m)
{
    double w_e, w_in, G = gear_factor(p, m->gear);
    speeds(p, m, m->y, &w_e, &w_in);
    if (!m->stalled && w_e < p->stall) {
        m->stalled = 1;
        cfmu_info(c, "step from t = %.9g s: engine stalled at %g rad/s", c->time, w_e);
    }
    if (m->stalled && !m->stopped && w_e <= 0.0) {
        m->stopped = 1;
        cfmu_info(c, "step from t = %.9g s: engine stopped", c->time);
    }
    project(p, m, m->y);
    speeds(p, m, m->y, &w_e, &w_in);
    if (!m->locked && m->dir * (w_e - w_in) < 0.0) { /* the slip crossed zero: land on it */
        if (m->stopped) {
            m->y[W_IN] = 0.0;
            if (G > 0.0) m->y[VEL] = 0.0;
        } else if (G > 0.0) {
            m->y[W_E] = G * m->y[VEL];
        } else {
            m->y[W_IN] = m->y[W_E];
        }
    }
    decide(c, p, u, m);
}

/* advance the state over one substep dt, locating the events in it */
static void substep(CfmuInstance *c, const Par *p, const Input *u, CfmuModel *m, double dt)
{
    double left = dt, y1[N_Y];
    int events = 0;
    while (left > 0.0) {
        double lo = 0.0, hi = left;
        rk4(p, u, m, m->y, left, y1);
        if (!event(p, u, m, y1)) {
            memcpy(m->y, y1, sizeof y1);
            return;
        }
        if (++events > MAX_EVENTS) { /* a guard against zero-length loops: accept and decide */
            memcpy(m->y, y1, sizeof y1);
            transition(c, p, u, m);
            return;
        }
        /* bisection of the step length: the first time the event has happened */
        for (int i = 0; i < 80 && hi - lo > 1e-12 * dt; i++) {
            double mid = 0.5 * (lo + hi);
            rk4(p, u, m, m->y, mid, y1);
            if (event(p, u, m, y1)) hi = mid;
            else lo = mid;
        }
        rk4(p, u, m, m->y, hi, y1);
        memcpy(m->y, y1, sizeof y1);
        transition(c, p, u, m);
        left -= hi;
    }
}

static void write_outputs(CfmuInstance *c, const Par *p, const Input *u, const CfmuModel *m)
{
    double w_e, w_in, dy[N_Y], tc = rates(p, u, m, m->y, dy);
    speeds(p, m, m->y, &w_e, &w_in);
    c->v[VR_engine_speed] = w_e;
    c->v[VR_vehicle_speed] = m->y[VEL];
    c->v[VR_clutch_slip_speed] = w_e - w_in;
    c->v[VR_clutch_torque] = tc;
    c->v[VR_clutch_capacity] = u->cap;
    c->v[VR_release_force] = release_force(u->x);
    c->v[VR_clutch_locked] = m->locked;
    c->v[VR_engine_stalled] = m->stalled;
    c->v[VR_engine_work] = m->y[E_ENGINE];
    c->v[VR_clutch_heat] = m->y[E_HEAT];
    c->v[VR_driveline_loss] = m->y[E_LOSS];
    c->v[VR_resistance_work] = m->y[E_RESIST];
    c->v[VR_kinetic_energy] = kinetic_energy(p, m);
}

static int check(CfmuInstance *c, const Par *p, const Input *u)
{
    const double *v = c->v;
    double e_g = v[VR_gearbox_efficiency], e_f = v[VR_final_drive_efficiency];
    const struct {
        int vr, ok;
        const char *text;
    } rules[] = {
        {VR_engine_inertia, p->je > 0.0, "> 0 kg.m2"},
        {VR_input_inertia, p->jin > 0.0, "> 0 kg.m2"},
        {VR_idle_speed, p->idle > 0.0, "> 0 rad/s"},
        {VR_stall_speed, p->stall > 0.0 && p->stall < p->idle, "> 0 rad/s and below idle_speed"},
        {VR_engine_drag_torque, p->d0 >= 0.0, ">= 0 N.m"},
        {VR_engine_drag_coefficient, p->d1 >= 0.0, ">= 0 N.m.s/rad"},
        {VR_governor_proportional_gain, p->kp >= 0.0, ">= 0"},
        {VR_governor_integral_gain, p->ki >= 0.0, ">= 0 1/s"},
        {VR_clutch_friction_coefficient, p->mu > 0.0, "> 0"},
        {VR_clutch_static_friction_coefficient, p->mus >= p->mu, ">= clutch_friction_coefficient"},
        {VR_clutch_mean_radius, p->r > 0.0, "> 0 m"},
        {VR_clutch_clamp_force, p->f0 > 0.0, "> 0 N"},
        {VR_kiss_point, p->kiss > SPRING_X0, "> the diaphragm spring's contact point x0 (actuator.toml)"},
        {VR_gearbox_efficiency, e_g > 0.0 && e_g <= 1.0, "in (0, 1]"},
        {VR_final_drive_efficiency, e_f > 0.0 && e_f <= 1.0, "in (0, 1]"},
        {VR_final_drive_ratio, p->i_f > 0.0, "> 0"},
        {VR_vehicle_mass, p->mass > 0.0, "> 0 kg"},
        {VR_wheel_radius, p->rw > 0.0, "> 0 m"},
        {VR_wheel_inertia, v[VR_wheel_inertia] >= 0.0, ">= 0 kg.m2"},
        {VR_rolling_resistance, p->cr >= 0.0, ">= 0"},
        {VR_rolling_speed_scale, p->veps > 0.0, "> 0 m/s"},
        {VR_drag_area, p->cda >= 0.0, ">= 0 m2"},
        {VR_air_density, p->rho >= 0.0, ">= 0 kg/m3"},
        {VR_road_grade, fabs(p->grade) < 0.5 * M_PI, "within (-pi/2, pi/2) rad"},
        {VR_gravity, p->grav > 0.0, "> 0 m/s2"},
        {VR_internal_step, p->dt_max > 0.0, "> 0 s"},
        {VR_engine_speed_start, v[VR_engine_speed_start] >= 0.0, ">= 0 rad/s"},
    };
    for (size_t k = 0; k < sizeof rules / sizeof rules[0]; k++) {
        if (!rules[k].ok) {
            cfmu_error(c, "parameter %s = %.17g must be %s", CFMU_VARIABLES[rules[k].vr].name, v[rules[k].vr],
                       rules[k].text);
            return 1;
        }
    }
    if (u->gear < 0 || u->gear > GEAR_RATIOS_N) {
        cfmu_error(c, "input gear = %d must be 0 (neutral) .. %d", u->gear, GEAR_RATIOS_N);
        return 1;
    }
    if (!(full_load(p->idle) > -drag(p, p->idle))) {
        cfmu_error(c, "the engine cannot idle: full-load torque %g N.m at idle_speed = %g rad/s must exceed "
                   "the drag %g N.m there", full_load(p->idle), p->idle, -drag(p, p->idle));
        return 1;
    }
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    Par p;
    Input u;
    CfmuModel *m = c->m;
    double w0 = c->v[VR_engine_speed_start], t_full, t_drag;
    load(c, &p, &u);
    if (check(c, &p, &u)) return 1;
    memset(m, 0, sizeof *m);
    m->gear = u.gear;
    m->y[W_E] = w0;
    m->y[VEL] = c->v[VR_vehicle_speed_start];
    m->y[W_IN] = m->gear > 0 ? gear_factor(&p, m->gear) * m->y[VEL] : w0; /* neutral: disc with the engine */
    m->stalled = w0 < p.stall; /* an engine started below the stall speed is off */
    m->stopped = w0 <= 0.0;
    /* the governor's integrator starts at the throttle that holds idle speed: T_e(idle) = 0 */
    t_full = full_load(p.idle);
    t_drag = drag(&p, p.idle);
    m->y[GOV] = -t_drag / (t_full - t_drag);
    project(&p, m, m->y);
    decide(c, &p, &u, m);
    write_outputs(c, &p, &u, m);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    Par p;
    Input u;
    CfmuModel preview = *c->m; /* the state is not changed: the new inputs act on a copy */
    fmi2Boolean logging = c->logging;
    c->logging = fmi2False; /* the step logs the mode changes */
    load(c, &p, &u);
    apply_gear(c, &p, &u, &preview);
    decide(c, &p, &u, &preview);
    write_outputs(c, &p, &u, &preview);
    c->logging = logging;
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    Par p;
    Input u;
    CfmuModel *m = c->m;
    double n, dt;
    (void)t;
    load(c, &p, &u);
    apply_gear(c, &p, &u, m);
    decide(c, &p, &u, m);
    n = ceil(h / p.dt_max - 1e-9);
    if (n < 1.0) n = 1.0;
    dt = h / n;
    for (double k = 0.0; k < n; k += 1.0) substep(c, &p, &u, m, dt);
    for (int i = 0; i < N_Y; i++) {
        if (!isfinite(m->y[i])) {
            cfmu_error(c, "the state became non-finite (component %d) at t = %.17g s", i, t + h);
            return 1;
        }
    }
    write_outputs(c, &p, &u, m);
    return 0;
}
