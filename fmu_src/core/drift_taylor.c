#include "drift_taylor.h"

#include <math.h>

int drift_taylor_order(double tol) {
    const double order = ceil(0.7 * -log(tol));
    return order < 8 ? 8 : order > DRIFT_TAYLOR_MAX_ORDER ? DRIFT_TAYLOR_MAX_ORDER : (int)order;
}

static void earth_to_inertial(double tau, const double K[3], double k[3]) {
    const double c = cos(tau), s = sin(tau);
    k[0] = c * K[0] - s * K[1];
    k[1] = s * K[0] + c * K[1];
    k[2] = K[2];
}

void drift_taylor_init(DriftTaylor *s, double tau0, const double k0[3], double tol) {
    s->t = s->t_old = tau0;
    s->t_stop = HUGE_VAL;
    s->tol = tol;
    s->order = drift_taylor_order(tol);
    s->has_step = 0;
    s->n_steps = 0;
    double k[3] = {k0[0], k0[1], k0[2]};
    normalize3(k);
    const double c = cos(tau0), sn = sin(tau0);
    s->K[0] = c * k[0] + sn * k[1];
    s->K[1] = -sn * k[0] + c * k[1];
    s->K[2] = k[2];
    for (int i = 0; i < 3; i++) {
        s->k[i] = k[i];
        /* until the first step the series is the point itself */
        s->series[i][0] = s->K[i];
        for (int n = 1; n <= DRIFT_TAYLOR_MAX_ORDER; n++) s->series[i][n] = 0.0;
    }
}

/* With two harmonics, A = a0 + a1 C and B = b0 + b1 C, and since U x K is linear in K,
 *     K' = U x (a0 K + a1 P) + b0 (U |K|^2 - P) + b1 (U |K|^2 C - Q) + (K_y, -K_x, 0)
 * with P = C K and Q = C P: six Cauchy products an order, where A (U x K) and B (...) as
 * written take nine. The products' terms are kept component by component in rows of four
 * (the fourth is 0): each sum over j is then four independent accumulators that vector
 * units take at once, where sums along j wait on each addition. Two accumulators a row,
 * for even and odd j, halve that wait. */
static void series_two_harmonics(const DriftField *field, const double K0[3], int p,
                                 double x[3][DRIFT_TAYLOR_MAX_ORDER + 1]) {
    enum { N = DRIFT_TAYLOR_MAX_ORDER + 1 };
    const double r = field->cos_lat, z = field->sin_lat;
    const double kk = K0[0] * K0[0] + K0[1] * K0[1] + K0[2] * K0[2];
    const double a0 = field->a_power[0], a1 = field->a_power[1];
    const double b0 = field->b_power[0], b1 = field->b_power[1];
    double c[N], rows[N][4], prods[N][4]; /* rows: K's terms; prods: P's */
    for (int i = 0; i < 3; i++) rows[0][i] = x[i][0] = K0[i];
    rows[0][3] = 0.0;
    for (int n = 0; n < p; n++) {
        c[n] = r * rows[n][0] + z * rows[n][2];
        double pe[4] = {0.0, 0.0, 0.0, 0.0}, po[4] = {0.0, 0.0, 0.0, 0.0};
        double qe[4] = {0.0, 0.0, 0.0, 0.0}, qo[4] = {0.0, 0.0, 0.0, 0.0};
        int j = 0;
        for (; j + 1 < n; j += 2) {
            const double ce = c[n - j], co = c[n - j - 1];
            for (int i = 0; i < 4; i++) {
                pe[i] += rows[j][i] * ce;
                qe[i] += prods[j][i] * ce;
                po[i] += rows[j + 1][i] * co;
                qo[i] += prods[j + 1][i] * co;
            }
        }
        for (; j < n; j++)
            for (int i = 0; i < 4; i++) {
                pe[i] += rows[j][i] * c[n - j];
                qe[i] += prods[j][i] * c[n - j];
            }
        double pn[4], qn[4]; /* P_n, then Q_n with P_n's own term */
        for (int i = 0; i < 4; i++) {
            pn[i] = (pe[i] + po[i]) + rows[n][i] * c[0];
            prods[n][i] = pn[i];
            qn[i] = (qe[i] + qo[i]) + pn[i] * c[0];
        }
        const double *k = rows[n];
        const double s0 = a0 * k[0] + a1 * pn[0], s1 = a0 * k[1] + a1 * pn[1], s2 = a0 * k[2] + a1 * pn[2];
        const double up = (n == 0 ? b0 * kk : 0.0) + b1 * kk * c[n]; /* the factor of U */
        const double inv = 1.0 / (double)(n + 1);
        rows[n + 1][0] = (-z * s1 + r * up - b0 * pn[0] - b1 * qn[0] + k[1]) * inv;
        rows[n + 1][1] = (z * s0 - r * s2 - b0 * pn[1] - b1 * qn[1] - k[0]) * inv;
        rows[n + 1][2] = (r * s1 + z * up - b0 * pn[2] - b1 * qn[2]) * inv;
        rows[n + 1][3] = 0.0;
        for (int i = 0; i < 3; i++) x[i][n + 1] = rows[n + 1][i];
    }
}

/* The series of K about the current point to degree p, in x[3][p + 1]. With more than two
 * harmonics, A and B from the powers of C (d - 1 scalar products, one loop), then
 * P = C K, W = U x K, V = U |K|^2 - P and A W + B V in rows of four, as above. */
static void series(const DriftField *field, const double K0[3], int p, double x[3][DRIFT_TAYLOR_MAX_ORDER + 1]) {
    enum { N = DRIFT_TAYLOR_MAX_ORDER + 1 };
    if (field->n_harmonics <= 2) {
        series_two_harmonics(field, K0, p, x);
        return;
    }
    const double r = field->cos_lat, z = field->sin_lat;
    const double U[4] = {r, 0.0, z, 0.0};
    const double kk = K0[0] * K0[0] + K0[1] * K0[1] + K0[2] * K0[2];
    const double *pa = field->a_power, *pb = field->b_power;
    /* powers[n][d]: the terms of C^(d + 1), d < DRIFT_HARMONICS - 1 (the degree of A and B;
     * fewer harmonics have zero coefficients above theirs): fixed lengths keep the loops
     * over d whole vectors (eight: measured faster than five) */
    enum { DEGREE = DRIFT_HARMONICS - 1 };
    double powers[N][8], a[N], b[N], rows[N][4], w[N][4], v[N][4];
    for (int i = 0; i < 3; i++) rows[0][i] = x[i][0] = K0[i];
    rows[0][3] = 0.0;
    for (int n = 0; n < p; n++) {
        const double *k = rows[n];
        powers[n][0] = r * k[0] + z * k[2];
        double partial[8] = {0.0}; /* partial[d]: C^(d + 2) but for its j = n term */
        for (int j = 0; j < n; j++) {
            const double cj = powers[n - j][0];
            for (int d = 0; d < 8; d++) partial[d] += powers[j][d] * cj;
        }
        for (int d = 1; d < DEGREE; d++) powers[n][d] = partial[d - 1] + powers[n][d - 1] * powers[0][0];
        for (int d = DEGREE; d < 8; d++) powers[n][d] = 0.0;
        double an = n == 0 ? pa[0] : 0.0, bn = n == 0 ? pb[0] : 0.0;
        for (int d = 0; d < DEGREE; d++) {
            an += pa[d + 1] * powers[n][d];
            bn += pb[d + 1] * powers[n][d];
        }
        a[n] = an;
        b[n] = bn;
        w[n][0] = -z * k[1];
        w[n][1] = z * k[0] - r * k[2];
        w[n][2] = r * k[1];
        w[n][3] = 0.0;
        /* P_n and sum_j A_j W_(n-j) + B_j V_(n-j) but for the terms of W_n and V_n */
        double pn[4] = {0.0, 0.0, 0.0, 0.0}, gw[4] = {0.0, 0.0, 0.0, 0.0}, gv[4] = {0.0, 0.0, 0.0, 0.0};
        for (int j = 0; j < n; j++) {
            const double cj = powers[n - j][0], aj = a[n - j], bj = b[n - j];
            for (int i = 0; i < 4; i++) {
                pn[i] += rows[j][i] * cj;
                gw[i] += aj * w[j][i];
                gv[i] += bj * v[j][i];
            }
        }
        for (int i = 0; i < 4; i++) {
            pn[i] += k[i] * powers[0][0];
            v[n][i] = (n == 0 ? U[i] * kk : 0.0) - pn[i];
        }
        double g[4];
        for (int i = 0; i < 4; i++) g[i] = (gw[i] + a[0] * w[n][i]) + (gv[i] + b[0] * v[n][i]);
        const double inv = 1.0 / (double)(n + 1);
        rows[n + 1][0] = (g[0] + k[1]) * inv;
        rows[n + 1][1] = (g[1] - k[0]) * inv;
        rows[n + 1][2] = g[2] * inv;
        rows[n + 1][3] = 0.0;
        for (int i = 0; i < 3; i++) x[i][n + 1] = rows[n + 1][i];
    }
}

static double max_abs3(const DriftTaylor *s, int n) {
    return fmax(fabs(s->series[0][n]), fmax(fabs(s->series[1][n]), fabs(s->series[2][n])));
}

/* The series at ds, its even and odd terms as two polynomials in ds^2: six independent
 * chains of half the length, where one Horner chain a component waits on each step. */
static void horner(const DriftTaylor *s, double ds, double K[3]) {
    const int p = s->order, top_even = p - p % 2, top_odd = p - 1 + p % 2;
    const double ds2 = ds * ds;
    for (int i = 0; i < 3; i++) {
        const double *c = s->series[i];
        double even = c[top_even], odd = c[top_odd];
        for (int n = top_even - 2; n >= 0; n -= 2) even = c[n] + ds2 * even;
        for (int n = top_odd - 2; n >= 1; n -= 2) odd = c[n] + ds2 * odd;
        K[i] = even + ds * odd;
    }
}

int drift_taylor_step(DriftTaylor *s, const DriftField *field) {
    const int p = s->order;
    series(field, s->K, p, s->series);
    /* the step whose last two terms are each within the tolerance */
    double h = DRIFT_TAYLOR_MAX_STEP;
    for (int n = p - 1; n <= p; n++) {
        const double e = max_abs3(s, n);
        if (e > 0) h = fmin(h, pow(s->tol / e, 1.0 / (double)n));
    }
    if (!(h > 0) || !isfinite(h)) return -1;
    const int ends_at_stop = s->t + h >= s->t_stop;
    if (ends_at_stop) h = s->t_stop - s->t;
    double K[3];
    horner(s, h, K);
    normalize3(K);
    s->t_old = s->t;
    s->t = ends_at_stop ? s->t_stop : s->t + h;
    for (int i = 0; i < 3; i++) s->K[i] = K[i];
    earth_to_inertial(s->t, K, s->k);
    s->has_step = 1;
    s->n_steps++;
    return isfinite(K[0] + K[1] + K[2]) ? 0 : -1;
}

void drift_taylor_dense(const DriftTaylor *s, double tau, double k[3]) {
    double K[3];
    horner(s, tau - s->t_old, K);
    earth_to_inertial(tau, K, k);
}
