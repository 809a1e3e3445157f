/* Dahlquist (as the Modelica Reference FMU): x' = -k x, x(0) = 1, integrated exactly over each step
 * (x := x exp(-k h)), so x(t) = exp(-k t). */
#include "cfmu.h"

#include <math.h>

struct CfmuModel {
    int unused; /* the state is x itself (c->v[VR_x]) */
};
CFMU_MODEL_SIZE

int cfmu_model_setup(CfmuInstance *c)
{
    c->v[VR_time] = c->time;
    c->v[VR_der_x] = -c->v[VR_k] * c->v[VR_x];
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    c->v[VR_x] *= exp(-c->v[VR_k] * h);
    c->v[VR_der_x] = -c->v[VR_k] * c->v[VR_x];
    c->v[VR_time] = t + h;
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}
