/* The part every stateless block shares: no state of its own, and setup and step only compute the
 * outputs from the inputs and parameters (direct feedthrough). A block includes this after cfmu.h,
 * writes CFMU_FEEDTHROUGH_BLOCK once, and defines cfmu_model_outputs. */
#ifndef FEEDTHROUGH_H
#define FEEDTHROUGH_H

#define CFMU_FEEDTHROUGH_BLOCK                                          \
    struct CfmuModel {                                                  \
        int unused; /* no state */                                      \
    };                                                                  \
    CFMU_MODEL_SIZE                                                     \
    int cfmu_model_setup(CfmuInstance *c) { return cfmu_model_outputs(c); } \
    int cfmu_model_step(CfmuInstance *c, double t, double h)            \
    {                                                                   \
        (void)t;                                                        \
        (void)h;                                                        \
        return cfmu_model_outputs(c);                                   \
    }

#endif
