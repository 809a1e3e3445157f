/* DiscreteIntegrator (as Simulink exports a fixed-step discrete model): Out1[n+1] = Out1[n] + K Ts In1[n]
 * at the sample time Ts = 10 ms of the DefaultExperiment; a communication step runs the whole samples
 * it spans and must be a multiple of Ts. With In1 held, Out1(t) = x0 + K In1 t. */
#include "cfmu.h"

#include <math.h>

#define TS 0.01 /* s: the fixed step of the generated code */

struct CfmuModel {
    int unused; /* the state is Out1 itself */
};
CFMU_MODEL_SIZE

int cfmu_model_setup(CfmuInstance *c)
{
    c->v[VR_Out1] = c->v[VR_x0];
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    double samples = round(h / TS);
    (void)t;
    if (samples < 1.0 || fabs(samples * TS - h) > 1e-9 * h) {
        cfmu_error(c, "communication step %g s is not a multiple of the sample time %g s", h, TS);
        return 1;
    }
    for (long n = 0; n < (long)samples; n++) c->v[VR_Out1] += c->v[VR_K] * TS * c->v[VR_In1];
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}
