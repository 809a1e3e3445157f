/* BouncingBall (as the Modelica Reference FMU): h' = v, v' = g; when h reaches 0 falling, v := -e v, and
 * below v_min the ball rests on the ground. The flight is integrated in closed form and every impact
 * inside a communication step is located exactly (an event inside a step). */
#include "cfmu.h"

#include <math.h>

struct CfmuModel {
    int resting; /* the ball lies on the ground */
};
CFMU_MODEL_SIZE

static void derivatives(CfmuInstance *c)
{
    c->v[VR_der_h] = c->v[VR_v];
    c->v[VR_der_v] = c->m->resting ? 0.0 : c->v[VR_g];
}

int cfmu_model_setup(CfmuInstance *c)
{
    if (!(c->v[VR_g] < 0.0)) {
        cfmu_error(c, "g = %g m/s2: the ball must fall (g < 0)", c->v[VR_g]);
        return 1;
    }
    c->m->resting = 0;
    c->v[VR_time] = c->time;
    derivatives(c);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double dt)
{
    double g = c->v[VR_g], h = c->v[VR_h], v = c->v[VR_v], left = dt;
    while (left > 0.0 && !c->m->resting) {
        /* the first s > 0 with h + v s + g s^2 / 2 = 0 (g < 0, h >= 0) */
        double impact = (-v - sqrt(fmax(v * v - 2.0 * g * h, 0.0))) / g;
        if (impact > left) {
            h += v * left + 0.5 * g * left * left;
            v += g * left;
            break;
        }
        left -= impact;
        h = 0.0;
        v = -c->v[VR_e] * (v + g * impact); /* the event: the ball bounces */
        if (v < c->v[VR_v_min]) {
            v = 0.0;
            c->m->resting = 1;
        }
    }
    c->v[VR_h] = h;
    c->v[VR_v] = v;
    c->v[VR_time] = t + dt;
    derivatives(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}
