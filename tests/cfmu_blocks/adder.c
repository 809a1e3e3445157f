/* Adder: y = w1 u1 + w2 u2, direct feedthrough; a block of the SSP corpus (tests/ssp_corpus). */
#include "cfmu.h"

struct CfmuModel {
    int unused; /* no state */
};
CFMU_MODEL_SIZE

int cfmu_model_outputs(CfmuInstance *c)
{
    c->v[VR_y] = c->v[VR_w1] * c->v[VR_u1] + c->v[VR_w2] * c->v[VR_u2];
    return 0;
}

int cfmu_model_setup(CfmuInstance *c)
{
    return cfmu_model_outputs(c);
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    (void)t;
    (void)h;
    return cfmu_model_outputs(c);
}
