/* Threshold: Boolean above = (u > threshold) xor invert (Boolean input) xor active_low (Boolean
 * parameter); level = above as a Real (1 or 0); direct feedthrough. A block of the SSP corpus. */
#include "cfmu.h"
#include "feedthrough.h"

CFMU_FEEDTHROUGH_BLOCK

int cfmu_model_outputs(CfmuInstance *c)
{
    int above = c->v[VR_u] > c->v[VR_threshold];
    if (c->v[VR_invert] != 0.0)
        above = !above;
    if (c->v[VR_active_low] != 0.0)
        above = !above;
    c->v[VR_above] = above ? 1.0 : 0.0;
    c->v[VR_level] = above ? 1.0 : 0.0;
    return 0;
}
