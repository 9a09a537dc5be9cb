/* Hand-written C reference of smcde's multi-input closed loop on the two-link arm of
 * benchmarks/mimo/arm.toml: q'' = M(q)^-1 (tau - C(q, q') q' - g(q)), y_d = (0.5 sin t,
 * 0.5 cos t); per joint the law of Eq. 14 for n = 2 (sat(s/phi) switching, the -k s
 * term) on the controller's model (p_hat), v = B_hat^-1 w = M_hat(q) w, u = sat(v), the
 * auxiliary system of Eq. 11 per joint stepped by its exact ZOH matrices (phi_m, gamma
 * from the caller) and driven by B_hat delta_u = M_hat^-1 delta_u; `substeps` RK4 steps
 * per sample on the true parameters (p). Logs x, lambda, e, s, v, u, delta_u like
 * smcde.simulate. Compiled at benchmark time with gcc -O2. */
#include <math.h>

/* p: m1, m2, l1, lc1, lc2, I1, I2, g */
static void mass(const double *p, double q2, double *m11, double *m12, double *m22)
{
    double c2 = cos(q2);
    *m11 = p[0] * p[3] * p[3] + p[1] * (p[2] * p[2] + p[4] * p[4] + 2.0 * p[2] * p[4] * c2)
           + p[5] + p[6];
    *m12 = p[1] * (p[4] * p[4] + p[2] * p[4] * c2) + p[6];
    *m22 = p[1] * p[4] * p[4] + p[6];
}

/* n = C(q, q') q' + g(q) */
static void torques(const double *p, const double *x, double *n1, double *n2)
{
    double hc = p[1] * p[2] * p[4] * sin(x[2]);
    double g12 = p[1] * p[4] * p[7] * cos(x[0] + x[2]);
    *n1 = -hc * (2.0 * x[1] * x[3] + x[3] * x[3]) + (p[0] * p[3] + p[1] * p[2]) * p[7] * cos(x[0])
          + g12;
    *n2 = hc * x[1] * x[1] + g12;
}

/* x' with tau held: q'' = M^-1 (tau - n) */
static void rate(const double *p, const double *x, const double *tau, double *out)
{
    double m11, m12, m22, n1, n2;
    mass(p, x[2], &m11, &m12, &m22);
    torques(p, x, &n1, &n2);
    double det = m11 * m22 - m12 * m12;
    double r1 = tau[0] - n1, r2 = tau[1] - n2;
    out[0] = x[1];
    out[1] = (m22 * r1 - m12 * r2) / det;
    out[2] = x[3];
    out[3] = (m11 * r2 - m12 * r1) / det;
}

static double sat1(double q) { return q > 1.0 ? 1.0 : (q < -1.0 ? -1.0 : q); }

void run_arm(long count, long substeps, double ts, const double *p, const double *p_hat,
             const double *u_max, const double *c1, const double *mm, const double *eta,
             const double *k, const double *phi, const double *phi_m, const double *gamma,
             double *out_x, double *out_lam, double *out_sig)
{
    double x[4] = {0.0, 0.0, 0.0, 0.0}, lam[4] = {0.0, 0.0, 0.0, 0.0};
    double h = ts / substeps, half = h / 2.0;
    for (long kk = 0; kk < count; ++kk) {
        double t = kk * ts;
        double yd[2][3] = {{0.5 * sin(t), 0.5 * cos(t), -0.5 * sin(t)},
                           {0.5 * cos(t), -0.5 * sin(t), -0.5 * cos(t)}};
        /* the controller's model at x_k: f_hat = -M_hat^-1 n_hat, B_hat = M_hat^-1 */
        double m11, m12, m22, n1, n2;
        mass(p_hat, x[2], &m11, &m12, &m22);
        torques(p_hat, x, &n1, &n2);
        double det = m11 * m22 - m12 * m12;
        double f_hat[2] = {-(m22 * n1 - m12 * n2) / det, -(m11 * n2 - m12 * n1) / det};
        double w[2], e[2], s[2];
        for (int i = 0; i < 2; ++i) {
            double l1 = lam[2 * i], l2 = lam[2 * i + 1];
            double a = mm[2 * i], b = mm[2 * i + 1];
            double e0 = x[2 * i] - yd[i][0] - l1;
            double e1 = x[2 * i + 1] - yd[i][1] - (-a * l1 + l2);
            double si = c1[i] * e0 + e1;
            e[i] = e0; s[i] = si;
            w[i] = -c1[i] * e1 + yd[i][2] + (a * a * l1 - (a + b) * l2) - f_hat[i]
                   - eta[i] * sat1(si / phi[i]) - k[i] * si;
        }
        double v[2] = {m11 * w[0] + m12 * w[1], m12 * w[0] + m22 * w[1]};
        double u[2], du[2];
        for (int j = 0; j < 2; ++j) {
            u[j] = v[j] > u_max[j] ? u_max[j] : (v[j] < -u_max[j] ? -u_max[j] : v[j]);
            du[j] = u[j] - v[j];
        }
        for (int q = 0; q < 4; ++q) { out_x[4 * kk + q] = x[q]; out_lam[4 * kk + q] = lam[q]; }
        for (int i = 0; i < 2; ++i) {
            out_sig[(0 * 2 + i) * count + kk] = e[i];
            out_sig[(1 * 2 + i) * count + kk] = s[i];
            out_sig[(2 * 2 + i) * count + kk] = v[i];
            out_sig[(3 * 2 + i) * count + kk] = u[i];
            out_sig[(4 * 2 + i) * count + kk] = du[i];
        }
        if (kk == count - 1) break;
        double drive[2] = {(m22 * du[0] - m12 * du[1]) / det, (m11 * du[1] - m12 * du[0]) / det};
        for (long j = 0; j < substeps; ++j) {
            double k1[4], k2[4], k3[4], k4[4], xs[4];
            rate(p, x, u, k1);
            for (int q = 0; q < 4; ++q) xs[q] = x[q] + half * k1[q];
            rate(p, xs, u, k2);
            for (int q = 0; q < 4; ++q) xs[q] = x[q] + half * k2[q];
            rate(p, xs, u, k3);
            for (int q = 0; q < 4; ++q) xs[q] = x[q] + h * k3[q];
            rate(p, xs, u, k4);
            for (int q = 0; q < 4; ++q)
                x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q]);
        }
        for (int i = 0; i < 2; ++i) {
            const double *f = phi_m + 4 * i, *g = gamma + 2 * i;
            double l1 = lam[2 * i], l2 = lam[2 * i + 1];
            lam[2 * i] = f[0] * l1 + f[1] * l2 + g[0] * drive[i];
            lam[2 * i + 1] = f[2] * l1 + f[3] * l2 + g[1] * drive[i];
        }
    }
}
