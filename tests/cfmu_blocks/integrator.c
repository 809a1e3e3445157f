/* Integrator: y' = u from y(0) = y0, exact over a step for an input held over it (y += u h); no direct
 * feedthrough. A block of the SSP corpus (tests/ssp_corpus); one source, two interfaces (m and mm). */
#include "cfmu.h"

struct CfmuModel {
    double y; /* state, in the unit of y */
};
CFMU_MODEL_SIZE

int cfmu_model_setup(CfmuInstance *c)
{
    c->m->y = c->v[VR_y0];
    c->v[VR_y] = c->m->y;
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    (void)t;
    c->m->y += c->v[VR_u] * h;
    c->v[VR_y] = c->m->y;
    return 0;
}
