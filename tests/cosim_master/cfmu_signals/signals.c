/* Signals: Integer and Boolean signals and a parameter chain on the cfmu layer, for the master's tests of
 * every FMI 2.0 type. Direct feedthrough: b_not = !b_in, k_twice = 2 k_in + k_offset, x_out = gain x_in;
 * states: count (steps taken with b_in true), ticks (steps taken); calculatedParameter gain_x10. */
#include "cfmu.h"

struct CfmuModel {
    int count;
    int ticks;
};
CFMU_MODEL_SIZE

int cfmu_model_outputs(CfmuInstance *c)
{
    c->v[VR_b_not] = c->v[VR_b_in] != 0.0 ? 0.0 : 1.0;
    c->v[VR_k_twice] = 2.0 * c->v[VR_k_in] + c->v[VR_k_offset];
    c->v[VR_x_out] = c->v[VR_gain] * c->v[VR_x_in];
    c->v[VR_count] = c->m->count;
    c->v[VR_ticks] = c->m->ticks;
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    c->m->count = 0;
    c->m->ticks = 0;
    c->v[VR_gain_x10] = 10.0 * c->v[VR_gain];
    return cfmu_model_outputs(c);
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    (void)t;
    (void)h;
    if (c->v[VR_b_in] != 0.0) c->m->count++;
    c->m->ticks++;
    return cfmu_model_outputs(c);
}
