/* The winding's va(x3) map at armature resistance R for the clutch C FMUs (ClutchActuatorC,
 * TripleStepControllerC), as clutch_fmu.plant.voltage_map.VoltageMap.with_resistance defines it: the
 * table's knot voltages shifted by (R - R_table) x_k and its knot slopes by (R - R_table), so the
 * Hermite cubic between the knots and the linear extrapolation are va_table(x3) + (R - R_table) x3
 * (eq. 5c, Fig. 6; the brush drop near zero current stays). Header-only (each FMU ships it). */
#ifndef VA_WINDING_H
#define VA_WINDING_H

#include <math.h>

/* The smallest dva/di [V/A] of a map (VoltageMap.min_slope): each interval's (m_k + t (2 c2 + 3 c3 t)) / h_k
 * at t = 0, 1 and at its vertex, and the end slopes that hold outside the knots. */
static double va_min_slope(const double *x, const double *y, const double *s, int n)
{
    double low = s[0] < s[n - 1] ? s[0] : s[n - 1];
    for (int k = 0; k < n - 1; k++) {
        double h = x[k + 1] - x[k], m0 = s[k] * h, m1 = s[k + 1] * h;
        double c2 = 3.0 * (y[k + 1] - y[k]) - 2.0 * m0 - m1, c3 = 2.0 * (y[k] - y[k + 1]) + m0 + m1;
        double ts[3] = {0.0, 1.0, 0.0};
        int nt = 2;
        if (c3 > 0.0 && 0.0 < -c2 / (3.0 * c3) && -c2 / (3.0 * c3) < 1.0) ts[nt++] = -c2 / (3.0 * c3);
        for (int j = 0; j < nt; j++) {
            double d = (m0 + ts[j] * (2.0 * c2 + 3.0 * c3 * ts[j])) / h;
            if (d < low) low = d;
        }
    }
    return low;
}

/* y_out, s_out: the table (x, y, s; n knots) shifted to resistance r [Ohm] from the table's own r_table.
 * 0, or 1 if the shifted map decreases somewhere (then *table_min is the table's smallest slope, for
 * the caller's message). At r = r_table the table itself, bit for bit. */
static int va_winding(const double *x, const double *y, const double *s, int n, double r_table, double r,
                      double *y_out, double *s_out, double *table_min)
{
    double shift = r - r_table;
    for (int k = 0; k < n; k++) {
        y_out[k] = y[k];
        s_out[k] = s[k];
    }
    if (shift == 0.0) return 0;
    for (int k = 0; k < n; k++) {
        y_out[k] = y[k] + shift * x[k];
        s_out[k] = s[k] + shift;
    }
    if (va_min_slope(x, y_out, s_out, n) >= 0.0) return 0;
    *table_min = va_min_slope(x, y, s, n);
    return 1;
}

#endif
