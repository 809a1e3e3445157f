/* Counter: Integer n = n0 + increment * (steps taken); total = n + offset (Integer input, direct
 * feedthrough); n_real, total_real: n and total as Reals. A block of the SSP corpus (tests/ssp_corpus). */
#include "cfmu.h"

struct CfmuModel {
    int n;
};
CFMU_MODEL_SIZE

int cfmu_model_outputs(CfmuInstance *c)
{
    c->v[VR_n] = c->m->n;
    c->v[VR_n_real] = c->m->n;
    c->v[VR_total] = (double)c->m->n + c->v[VR_offset];
    c->v[VR_total_real] = c->v[VR_total];
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    c->m->n = (int)c->v[VR_n0];
    return cfmu_model_outputs(c);
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    (void)t;
    (void)h;
    c->m->n += (int)c->v[VR_increment];
    return cfmu_model_outputs(c);
}
