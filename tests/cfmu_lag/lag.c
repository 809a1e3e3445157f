/* Lag: a first-order lag y' = (u - y) / tau, the smallest model on the cfmu layer (a test of the
 * layer itself: every FMI call's checks are cfmu.c's). Exact discretization over each step. */
#include <math.h>

#include "cfmu.h"

struct CfmuModel {
    double y;      /* state [1] */
    int steps;     /* steps taken */
};
CFMU_MODEL_SIZE

int cfmu_model_setup(CfmuInstance *c)
{
    if (c->v[VR_tau] <= 0.0) {
        cfmu_error(c, "tau = %g s must be > 0", c->v[VR_tau]);
        return 1;
    }
    c->m->y = c->v[VR_y0];
    c->v[VR_y] = c->m->y;
    c->v[VR_steps] = 0;
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    c->v[VR_u_twice] = 2.0 * c->v[VR_u]; /* direct feedthrough */
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    (void)t;
    if (c->v[VR_u] > c->v[VR_fail_above]) {
        cfmu_error(c, "u = %g is above fail_above = %g", c->v[VR_u], c->v[VR_fail_above]);
        return 1;
    }
    c->m->y = c->v[VR_u] + (c->m->y - c->v[VR_u]) * exp(-h / c->v[VR_tau]);
    c->m->steps++;
    c->v[VR_y] = c->m->y;
    c->v[VR_steps] = c->m->steps;
    return cfmu_model_outputs(c);
}
