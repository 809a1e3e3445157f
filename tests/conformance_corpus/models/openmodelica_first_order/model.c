/* FirstOrderLag (as OpenModelica exports Modelica.Blocks.Continuous.FirstOrder): T y' = k u - y, with
 * the alias variables OpenModelica writes (y and lag.y, u and lag.u, k and lag.k share a value
 * reference: one value in cfmu's table). Integrated exactly over each step with u held. */
#include "cfmu.h"

#include <math.h>

struct CfmuModel {
    int unused; /* the state is lag.y itself */
};
CFMU_MODEL_SIZE

static void derivative(CfmuInstance *c)
{
    c->v[VR_der_lag_y] = (c->v[VR_lag_k] * c->v[VR_lag_u] - c->v[VR_lag_y]) / c->v[VR_lag_T];
}

int cfmu_model_setup(CfmuInstance *c)
{
    if (!(c->v[VR_lag_T] > 0.0)) {
        cfmu_error(c, "lag.T = %g s: the time constant must be > 0", c->v[VR_lag_T]);
        return 1;
    }
    derivative(c);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    double target = c->v[VR_k] * c->v[VR_u];
    (void)t;
    c->v[VR_lag_y] = target + (c->v[VR_lag_y] - target) * exp(-h / c->v[VR_lag_T]);
    derivative(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    derivative(c);
    return 0;
}
