/* MassSpring (as Dymola exports a Modelica.Mechanics.Translational model): m s'' = f - c s. Dymola's
 * aliases share a value reference: s = mass.s, v = der(mass.s) = mass.v, der(mass.v) = mass.a. With f
 * held over a step the motion is solved exactly: s - f/c rotates with v/w at w = sqrt(c/m). */
#include "cfmu.h"

#include <math.h>

struct CfmuModel {
    int unused; /* the states are mass.s and mass.v themselves */
};
CFMU_MODEL_SIZE

static void acceleration(CfmuInstance *c)
{
    c->v[VR_mass_a] = (c->v[VR_f] - c->v[VR_spring_c] * c->v[VR_mass_s]) / c->v[VR_mass_m];
}

int cfmu_model_setup(CfmuInstance *c)
{
    if (!(c->v[VR_mass_m] > 0.0 && c->v[VR_spring_c] > 0.0)) {
        cfmu_error(c, "mass.m = %g kg and spring.c = %g N/m must be > 0", c->v[VR_mass_m], c->v[VR_spring_c]);
        return 1;
    }
    acceleration(c);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    double w = sqrt(c->v[VR_spring_c] / c->v[VR_mass_m]), rest = c->v[VR_f] / c->v[VR_spring_c];
    double x = c->v[VR_mass_s] - rest, y = c->v[VR_mass_v] / w, cw = cos(w * h), sw = sin(w * h);
    (void)t;
    c->v[VR_mass_s] = rest + x * cw + y * sw;
    c->v[VR_mass_v] = w * (y * cw - x * sw);
    acceleration(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    acceleration(c);
    return 0;
}
