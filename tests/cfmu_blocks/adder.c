/* Adder: y = w1 u1 + w2 u2, direct feedthrough; a block of the SSP corpus (tests/ssp_corpus). */
#include "cfmu.h"
#include "feedthrough.h"

CFMU_FEEDTHROUGH_BLOCK

int cfmu_model_outputs(CfmuInstance *c)
{
    c->v[VR_y] = c->v[VR_w1] * c->v[VR_u1] + c->v[VR_w2] * c->v[VR_u2];
    return 0;
}
