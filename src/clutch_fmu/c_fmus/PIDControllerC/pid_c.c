/*
 * PIDControllerC: the paper's PID baseline (Gao et al. 2014), sampled, as another tool would ship it:
 * inputs ref_mm, pos_mm [mm], output duty_percent [%]. The law of clutch_fmu/control/pid.py, in SI
 * inside (inputs times M_PER_MM, duty divided by DUTY_PER_PERCENT):
 *
 *     e_k = y*_k - q(y_k)                                   q: the position ADC (adc_*)
 *     D_k = (Tf D_(k-1) + kd (e_k - e_(k-1))) / (Tf + Ts)   backward-Euler filtered derivative
 *     u_k = kp e_k + ki chi_k + D_k,   duty = clip(u_k, -1, 1)
 *     chi_(k+1) = chi_k + Ts (e_k + (duty - u_k) / (ki Tt))  back-calculation anti-windup (ki > 0)
 *
 * ADC: q(x) = lo + lsb clamp(round_half_even((x - lo) / lsb), 0, 2^bits - 1), lsb = (hi - lo) / 2^bits.
 *
 * Sampling (the rule of python_fmus/controller_slave.py): a sample at every communication point that is a
 * sample instant t0 + k t_sample (within GRID_TOLERANCE samples), the duty held in between; a step
 * may not span a sample instant. The pending sample is computed from the state and the inputs as
 * they are (cfmu_model_outputs: on fmi2GetReal after a set; at the end of a step: with the inputs
 * held) and committed by the next fmi2DoStep with the inputs as they are then. Unlike the Python
 * slave, which latches the sample at the first fmi2GetReal, inputs set again at the same instant
 * before the step still count (the hooks' contract: outputs never change the state).
 */
#include <math.h>

#include "cfmu.h"

typedef struct {
    double integral;    /* chi [m s] */
    double derivative;  /* D [1] */
    double last_error;  /* e(k-1) [m] */
    double unsaturated; /* u before saturation [1] */
} Pid;

struct CfmuModel {
    Pid pid;           /* the law's state after the last committed sample */
    double duty;       /* the duty held since the last sample [1] */
    double start_time; /* t0 of the sample grid [s] */
    int sample_due;    /* the current time is a sample instant whose sample is not committed yet */
};
CFMU_MODEL_SIZE

static double position_adc(const CfmuInstance *c, double x)
{
    const double lo = c->v[VR_adc_min_mm] * M_PER_MM, hi = c->v[VR_adc_max_mm] * M_PER_MM;
    const int bits = (int)c->v[VR_adc_bits];
    const double lsb = ldexp(hi - lo, -bits), top = ldexp(1.0, bits) - 1.0;
    double count;
    if (c->v[VR_adc_enabled] == 0.0) return x;
    count = nearbyint((x - lo) / lsb); /* round half to even in the default rounding mode, as Python */
    return lo + lsb * (count < 0.0 ? 0.0 : count > top ? top : count);
}

static double gain(const CfmuInstance *c, int vr)
{
    return c->v[vr] * (c->v[VR_literal_gains] != 0.0 ? LITERAL_GAIN_SCALE : 1.0);
}

/* One sample of the law from state `in` and the inputs now: the saturated duty [1], the state in `out`. */
static double sample(const CfmuInstance *c, const Pid *in, Pid *out)
{
    const double kp = gain(c, VR_kp), ki = gain(c, VR_ki), kd = gain(c, VR_kd);
    const double ts = c->v[VR_t_sample], tf = c->v[VR_t_filter];
    const double error = c->v[VR_ref_mm] * M_PER_MM - position_adc(c, c->v[VR_pos_mm] * M_PER_MM);
    double u, applied;
    out->derivative = (tf * in->derivative + kd * (error - in->last_error)) / (tf + ts);
    out->last_error = error;
    u = kp * error + ki * in->integral + out->derivative;
    applied = u < -1.0 ? -1.0 : u > 1.0 ? 1.0 : u;
    out->integral = in->integral;
    if (ki > 0.0) out->integral += ts * (error + (applied - u) / (ki * c->v[VR_t_tracking]));
    out->unsaturated = u;
    return applied;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    double duty = c->m->duty;
    if (c->m->sample_due) {
        Pid pending;
        duty = sample(c, &c->m->pid, &pending);
    }
    c->v[VR_duty_percent] = duty / DUTY_PER_PERCENT;
    return 0;
}

static int positive(CfmuInstance *c, int vr, const char *unit)
{
    if (c->v[vr] > 0.0) return 1;
    cfmu_error(c, "%s must be > 0 %s, got %g", CFMU_VARIABLES[vr].name, unit, c->v[vr]);
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    CfmuModel *m = c->m;
    if (!positive(c, VR_t_sample, "s") || !positive(c, VR_t_filter, "s") || !positive(c, VR_t_tracking, "s"))
        return 1;
    if (!(c->v[VR_adc_max_mm] > c->v[VR_adc_min_mm])) {
        cfmu_error(c, "ADC range must have adc_max_mm > adc_min_mm, got [%g, %g] mm", c->v[VR_adc_min_mm],
                   c->v[VR_adc_max_mm]);
        return 1;
    }
    /* at rest: no integral, no derivative, the error of the first sample remembered */
    m->pid.integral = 0.0;
    m->pid.derivative = 0.0;
    m->pid.last_error = c->v[VR_ref_mm] * M_PER_MM - position_adc(c, c->v[VR_pos_mm] * M_PER_MM);
    m->pid.unsaturated = 0.0;
    m->duty = 0.0;
    m->start_time = c->time;
    m->sample_due = 1; /* the start time is a sample instant: the output shows its pending sample */
    return cfmu_model_outputs(c);
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    CfmuModel *m = c->m;
    const double ts = c->v[VR_t_sample];
    const double start = (t - m->start_time) / ts, end = (t + h - m->start_time) / ts;
    const double inner = floor(start + GRID_TOLERANCE) + 1.0; /* the first sample instant after t */
    if (inner < end - GRID_TOLERANCE) {
        cfmu_error(c,
                   "doStep from t = %.9g s over %.9g s spans the sample instant t = %.9g s: communication "
                   "points must include every sample instant (t_sample = %g s); use a step of t_sample or "
                   "a divisor of it",
                   t, h, m->start_time + inner * ts, ts);
        return 1;
    }
    if (m->sample_due) { /* commit the sample of this instant with the inputs as they are now */
        Pid next;
        m->duty = sample(c, &m->pid, &next);
        m->pid = next;
    }
    m->sample_due = fabs(end - nearbyint(end)) <= GRID_TOLERANCE;
    return cfmu_model_outputs(c);
}
