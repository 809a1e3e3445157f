/* Gain: y = k u (or -k u when negate), direct feedthrough; a block of the SSP corpus (tests/ssp_corpus). */
#include "cfmu.h"
#include "feedthrough.h"

CFMU_FEEDTHROUGH_BLOCK

int cfmu_model_outputs(CfmuInstance *c)
{
    double k = c->v[VR_negate] != 0.0 ? -c->v[VR_k] : c->v[VR_k];
    c->v[VR_y] = k * c->v[VR_u];
    return 0;
}
