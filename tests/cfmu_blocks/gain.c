/* Gain: y = k u (or -k u when negate), direct feedthrough; a block of the SSP corpus (tests/ssp_corpus). */
#include "cfmu.h"

struct CfmuModel {
    int unused; /* no state */
};
CFMU_MODEL_SIZE

int cfmu_model_outputs(CfmuInstance *c)
{
    double k = c->v[VR_negate] != 0.0 ? -c->v[VR_k] : c->v[VR_k];
    c->v[VR_y] = k * c->v[VR_u];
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
