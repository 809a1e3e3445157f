/* Stair (as the Modelica Reference FMU): counter starts at 1 and counts every full second of time, a
 * time event inside the step (a step over several seconds counts each of them). */
#include "cfmu.h"

#include <math.h>

#define EPS 1e-9 /* s: a time event this close to the step's end falls into the step */

struct CfmuModel {
    double next_event; /* s */
};
CFMU_MODEL_SIZE

int cfmu_model_setup(CfmuInstance *c)
{
    c->m->next_event = floor(c->time + EPS) + 1.0;
    c->v[VR_time] = c->time;
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    while (c->m->next_event <= t + h + EPS) { /* each time event inside the step */
        c->v[VR_counter] += 1.0;
        c->m->next_event += 1.0;
    }
    c->v[VR_time] = t + h;
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}
