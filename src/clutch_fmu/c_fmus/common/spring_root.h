/* The spring contact point of the clutch C FMUs (ClutchActuatorC, TripleStepControllerC), as
 * clutch_fmu.plant.spring.SpringLoad.from_coefficients defines it: the smallest x in [0, x_max] where
 * the cubic c0 + c1 x + c2 x^2 + c3 x^3 [N, x in m] rises through zero. Bisection on the rising pieces
 * between the polynomial's turning points; header-only (each FMU ships it in its sources/). */
#ifndef SPRING_ROOT_H
#define SPRING_ROOT_H

#include <math.h>

static double spring_cubic(const double c[4], double x) { return ((c[3] * x + c[2]) * x + c[1]) * x + c[0]; }

/* 0 and *x0 the contact point [m], or 1 if the cubic does not rise through zero within [0, x_max]. */
static int spring_rising_root(double c0, double c1, double c2, double c3, double x_max, double *x0)
{
    const double c[4] = {c0, c1, c2, c3};
    double cuts[4] = {0.0, x_max, x_max, x_max};
    int n = 1;
    { /* turning points: roots of 3 c3 x^2 + 2 c2 x + c1 inside the range, ascending */
        double a = 3.0 * c3, b = 2.0 * c2, cc = c1, r[2];
        int nr = 0;
        if (a != 0.0) {
            double disc = b * b - 4.0 * a * cc;
            if (disc > 0.0) {
                double q = -0.5 * (b + (b >= 0.0 ? sqrt(disc) : -sqrt(disc)));
                r[0] = q / a;
                r[1] = q != 0.0 ? cc / q : r[0];
                nr = 2;
                if (r[0] > r[1]) {
                    double s = r[0];
                    r[0] = r[1];
                    r[1] = s;
                }
            }
        } else if (b != 0.0) {
            r[0] = -cc / b;
            nr = 1;
        }
        for (int k = 0; k < nr; k++)
            if (r[k] > cuts[n - 1] && r[k] < x_max) cuts[n++] = r[k];
        cuts[n++] = x_max;
    }
    for (int k = 0; k + 1 < n; k++) {
        double lo = cuts[k], hi = cuts[k + 1];
        if (!(spring_cubic(c, lo) <= 0.0 && spring_cubic(c, hi) > 0.0)) continue; /* not rising here */
        for (;;) {
            double mid = 0.5 * (lo + hi);
            if (mid <= lo || mid >= hi) break;
            if (spring_cubic(c, mid) <= 0.0)
                lo = mid;
            else
                hi = mid;
        }
        *x0 = spring_cubic(c, lo) == 0.0 ? lo : hi;
        return 0;
    }
    return 1;
}

#endif
