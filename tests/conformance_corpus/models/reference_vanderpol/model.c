/* VanDerPol (as the Modelica Reference FMU): x0' = x1, x1' = mu (1 - x0^2) x1 - x0, integrated with
 * classical Runge-Kutta over internal steps of at most 1 ms. */
#include "cfmu.h"

#include <math.h>

#define MAX_STEP 1e-3 /* s */

struct CfmuModel {
    int unused; /* the states are x0, x1 themselves */
};
CFMU_MODEL_SIZE

static void f(double mu, const double x[2], double dx[2])
{
    dx[0] = x[1];
    dx[1] = mu * (1.0 - x[0] * x[0]) * x[1] - x[0];
}

static void derivatives(CfmuInstance *c)
{
    double x[2] = {c->v[VR_x0], c->v[VR_x1]}, dx[2];
    f(c->v[VR_mu], x, dx);
    c->v[VR_der_x0] = dx[0];
    c->v[VR_der_x1] = dx[1];
}

int cfmu_model_setup(CfmuInstance *c)
{
    c->v[VR_time] = c->time;
    derivatives(c);
    return 0;
}

int cfmu_model_step(CfmuInstance *c, double t, double h)
{
    double mu = c->v[VR_mu], x[2] = {c->v[VR_x0], c->v[VR_x1]};
    int n = (int)ceil(h / MAX_STEP - 1e-9);
    double dt = h / n;
    for (int i = 0; i < n; i++) {
        double k1[2], k2[2], k3[2], k4[2], y[2];
        f(mu, x, k1);
        for (int j = 0; j < 2; j++) y[j] = x[j] + 0.5 * dt * k1[j];
        f(mu, y, k2);
        for (int j = 0; j < 2; j++) y[j] = x[j] + 0.5 * dt * k2[j];
        f(mu, y, k3);
        for (int j = 0; j < 2; j++) y[j] = x[j] + dt * k3[j];
        f(mu, y, k4);
        for (int j = 0; j < 2; j++) x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    c->v[VR_x0] = x[0];
    c->v[VR_x1] = x[1];
    c->v[VR_time] = t + h;
    derivatives(c);
    return 0;
}

int cfmu_model_outputs(CfmuInstance *c)
{
    (void)c;
    return 0;
}
