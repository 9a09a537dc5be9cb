/* Hand-written C reference of the smcde closed loop for the benchmark: the paper
 * motor x1' = x2, x2' = b u + d(t), d = 10 sin t, y_d = sin t, with the law of
 * Eq. 14 for n = 2, sat(s/phi) switching, the auxiliary system of Eq. 11 stepped by
 * its exact ZOH matrices (phi_m, gamma from the caller), one RK4 step per sample,
 * d(t) evaluated at the stage times. Logs x, lambda, e, s, v, u, delta_u like
 * smcde.simulate. Compiled at benchmark time with gcc -O2. */
#include <math.h>

static double sat1(double q) { return q > 1.0 ? 1.0 : (q < -1.0 ? -1.0 : q); }

void run_loop(long count, double ts, double b, double b_hat, double u_max, double eta,
              double c1, double m1, double m2, double phi, const double *phi_m,
              const double *gamma, double *out_x, double *out_lam, double *out_sig)
{
    double x1 = 0.0, x2 = 0.0, l1 = 0.0, l2 = 0.0;
    double h = ts, half = ts / 2.0;
    /* first rows of A^0, A^1, A^2 for A = [[-m1, 1], [0, -m2]] */
    double r10 = -m1, r11 = 1.0, r20 = m1 * m1, r21 = -(m1 + m2);
    for (long k = 0; k < count; ++k) {
        double t = k * ts;
        double yd0 = sin(t), yd1 = cos(t), yd2 = -sin(t);
        double e0 = x1 - yd0 - l1;
        double e1 = x2 - yd1 - (r10 * l1 + r11 * l2);
        double s = c1 * e0 + e1;
        double big_m = -c1 * e1 + yd2 + (r20 * l1 + r21 * l2) - 0.0 - eta * sat1(s / phi);
        double v = big_m / b_hat;
        double u = v > u_max ? u_max : (v < -u_max ? -u_max : v);
        double du = u - v;
        out_x[2 * k] = x1; out_x[2 * k + 1] = x2;
        out_lam[2 * k] = l1; out_lam[2 * k + 1] = l2;
        out_sig[k] = e0; out_sig[count + k] = s; out_sig[2 * count + k] = v;
        out_sig[3 * count + k] = u; out_sig[4 * count + k] = du;
        if (k == count - 1) break;
        double bu = b * u;
        double d0 = 10.0 * sin(t), d1 = 10.0 * sin(t + half), d2 = 10.0 * sin(t + h);
        double k1a = x2, k1b = bu + d0;
        double k2a = x2 + half * k1b, k2b = bu + d1;
        double k3a = x2 + half * k2b, k3b = bu + d1;
        double k4a = x2 + h * k3b, k4b = bu + d2;
        x1 += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a);
        x2 += h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b);
        double drive = b_hat * du;
        double n1 = phi_m[0] * l1 + phi_m[1] * l2 + gamma[0] * drive;
        double n2 = phi_m[2] * l1 + phi_m[3] * l2 + gamma[1] * drive;
        l1 = n1; l2 = n2;
    }
}
