/* Feedthrough (as the Modelica Reference FMU): every output is its input, the continuous Real one plus
 * the fixed parameter; a Real, a discrete Real, an Integer, a Boolean and an Enumeration (an Integer
 * inside cfmu). The String parameter of the Reference FMU is left out: cfmu has no String variables. */
#include "cfmu.h"

struct CfmuModel {
    int unused; /* no state */
};
CFMU_MODEL_SIZE

static void feed(CfmuInstance *c)
{
    double *v = c->v;
    v[VR_Float64_continuous_output] = v[VR_Float64_continuous_input] + v[VR_Float64_fixed_parameter];
    v[VR_Float64_discrete_output] = v[VR_Float64_discrete_input];
    v[VR_Int32_output] = v[VR_Int32_input];
    v[VR_Boolean_output] = v[VR_Boolean_input];
    v[VR_Enumeration_output] = v[VR_Enumeration_input];
}

int cfmu_model_setup(CfmuInstance *c)
{
    c->v[VR_time] = c->time;
    feed(c);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    c->v[VR_time] = t + h;
    feed(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    feed(c);
    return 0;
}
