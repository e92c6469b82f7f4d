/*
 * The fixed base's Taylor integrator (drift_taylor.c) and the propagator that uses it,
 * against independent computations, on unequal mixed-sign coefficients with two and six
 * harmonics:
 * - the series satisfies the equation as drift_rhs writes it (the inertial frame, the
 *   vertical from cos and sin): the series' derivative, turned back to the inertial frame,
 *   against drift_rhs at points inside a step;
 * - the propagator against DOP853 on drift_rhs at tolerance 1e-15 over 30 days;
 * - the error falls with the tolerance and stays within a bound of it;
 * - the outputs are the same bits whatever the sample times, with stops and after a copy of
 *   the state; a stop inside a step is reached exactly; a field set at a stop is used.
 * Prints PASS/FAIL lines, exits 1 on a failure; tests/test_drift_segments.py runs it (also
 * under ASan/UBSan).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "drift_propagator.h"

static int n_failed = 0;

static void check(int ok, const char *what, double value) {
    if (!ok) n_failed++;
    printf("%s %s (%.3e)\n", ok ? "PASS" : "FAIL", what, value);
}

#define HOUR_TAU (7.292115e-5 * 3600.0)

/* The largest |dk/dtau - drift_rhs(tau, k)| over points of the first steps, relative to
 * |drift_rhs|, with dk/dtau from the series: Rz(tau) (K' + z x K). */
static double equation_residual(const DriftField *field, double rho0, double sigma0, double tol) {
    DriftTaylor s;
    double k0[3], worst = 0.0;
    axis_from_angles(rho0, sigma0, k0);
    drift_taylor_init(&s, 0.3, k0, tol);
    for (int step = 0; step < 5; step++) {
        if (drift_taylor_step(&s, field) != 0) return HUGE_VAL;
        for (int j = 0; j <= 8; j++) {
            const double ds = (s.t - s.t_old) * j / 8.0, tau = s.t_old + ds;
            double K[3] = {0, 0, 0}, dK[3] = {0, 0, 0};
            for (int i = 0; i < 3; i++)
                for (int n = s.order; n >= 0; n--) {
                    K[i] = s.series[i][n] + ds * K[i];
                    if (n > 0) dK[i] = n * s.series[i][n] + ds * dK[i];
                }
            const double c = cos(tau), sn = sin(tau);
            const double turned[3] = {dK[0] - K[1], dK[1] + K[0], dK[2]}; /* K' + z x K */
            const double k[3] = {c * K[0] - sn * K[1], sn * K[0] + c * K[1], K[2]};
            const double dk[3] = {c * turned[0] - sn * turned[1], sn * turned[0] + c * turned[1], turned[2]};
            double f[3];
            drift_rhs(tau, k, f, field);
            const double scale = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
            for (int i = 0; i < 3; i++) {
                const double e = fabs(dk[i] - f[i]) / scale;
                if (!(e <= worst)) worst = e;
            }
        }
    }
    return worst;
}

/* The axis hourly over `days` by the propagator against DOP853 + drift_rhs at 1e-15: the
 * largest great-circle difference (rad). */
static double versus_dop853(const DriftField *field, double rho0, double sigma0, double tol, int days) {
    DriftPropagator p;
    Dop853 s;
    double k0[3], worst = 0.0;
    drift_propagator_init(&p, field, rho0, sigma0, tol);
    axis_from_angles(rho0, sigma0, k0);
    dop853_init(&s, 3, 0.0, k0, 1e-15, 1e-15, DRIFT_MAX_STEP, drift_rhs, field);
    for (int i = 1; i <= 24 * days; i++) {
        const double tau = HOUR_TAU * i;
        AxisSample a;
        double k[3];
        if (drift_propagator_sample(&p, tau, &a) != DOP853_OK) return HUGE_VAL;
        while (s.t < tau)
            if (dop853_step(&s, drift_rhs, field) != DOP853_OK) return HUGE_VAL;
        if (tau < s.t) dop853_prepare_dense(&s, drift_rhs, field);
        dop853_dense(&s, tau, k);
        normalize3(k);
        const double e = great_circle_angle(a.k, k);
        if (!(e <= worst)) worst = e;
    }
    return worst;
}

/* Samples hourly over 3 days, optionally also every 7 minutes between them, with stops
 * every 5 hours (stops) and a copy of the state after 31 hours (copy): the hourly axes. */
static int hourly(const DriftField *field, int fine, int stops, int copy, double out[72][3]) {
    DriftPropagator p, q;
    if (drift_propagator_init(&p, field, 1.1, -0.4, 1e-12) != DOP853_OK) return -1;
    double next_stop = 5.0 * HOUR_TAU;
    if (stops) drift_propagator_set_stop(&p, next_stop);
    for (int i = 1; i <= 72; i++) {
        const double tau = HOUR_TAU * i;
        for (int j = 1; fine && j < 9; j++) {
            AxisSample a;
            const double t = tau - HOUR_TAU + j * (HOUR_TAU * 7.0 / 60.0);
            if (stops && t > next_stop) continue;
            if (drift_propagator_sample(&p, t, &a) != DOP853_OK) return -1;
        }
        AxisSample a;
        if (stops && tau > next_stop) {
            if (drift_propagator_sample(&p, next_stop, &a) != DOP853_OK) return -1;
            next_stop += 5.0 * HOUR_TAU;
            drift_propagator_set_stop(&p, next_stop);
        }
        if (drift_propagator_sample(&p, tau, &a) != DOP853_OK) return -1;
        for (int c = 0; c < 3; c++) out[i - 1][c] = a.k[c];
        if (copy && i == 31) {
            memcpy(&q, &p, sizeof p);
            memset(&p, 0xff, sizeof p);
            memcpy(&p, &q, sizeof q);
        }
    }
    return 0;
}

static double largest_difference(double a[72][3], double b[72][3]) {
    double worst = 0.0;
    for (int i = 0; i < 72; i++)
        for (int c = 0; c < 3; c++)
            if (!(fabs(a[i][c] - b[i][c]) <= worst)) worst = fabs(a[i][c] - b[i][c]);
    return worst;
}

/* The largest error over 30 days, against DOP853 at 1e-15, of a grid: unequal mixed-sign
 * coefficients (two harmonics, six, the paper's m = 0.1, a single m21 that settles the axis,
 * m = 0.3), latitudes 0, 45, 89 and -60 deg, initial axes on and 1 deg from both poles, at
 * 37 and 90 deg. An axis exactly on the site's vertical at a pole of the Earth is left
 * out: it is an unstable equilibrium, where both integrators only amplify rounding. */
static double grid_worst(double tol) {
    static const double m[5][DRIFT_HARMONICS][2] = {
        {{0.012, 0.009}, {-0.007, 0.011}},
        {{-0.02, -0.01}, {0.03, 0.02}},
        {{0.012, -0.009}, {-0.007, 0.011}, {0.0041, -0.0032}, {-0.0023, 0.0027}, {0.0017, -0.0014}, {-0.0011, 0.0012}},
        {{0.1, 0.1}, {0.1, 0.1}},
        {{0.3, -0.2}, {-0.25, 0.15}}};
    const double deg = 3.141592653589793 / 180.0;
    const double latitudes[4] = {0.0, 45.0 * deg, 89.0 * deg, -60.0 * deg};
    const double rhos[6] = {0.0, 1.0 * deg, 37.0 * deg, 90.0 * deg, 179.0 * deg, 180.0 * deg};
    double worst = 0.0;
    for (int c = 0; c < 5; c++)
        for (int l = 0; l < 4; l++)
            for (int r = 0; r < 6; r++) {
                DriftField field;
                double m1[DRIFT_HARMONICS], m2[DRIFT_HARMONICS];
                for (int h = 0; h < DRIFT_HARMONICS; h++) m1[h] = m[c][h][0], m2[h] = m[c][h][1];
                drift_field_init(&field, m1[0], m1[1], m2[0], m2[1], latitudes[l]);
                drift_field_set_harmonics(&field, m1, m2);
                const double e = versus_dop853(&field, rhos[r], 2.0, tol, 30);
                if (!(e <= worst)) worst = e;
            }
    return worst;
}

int main(int argc, char **argv) {
    if (argc == 3 && strcmp(argv[1], "grid") == 0) {
        const double tol = atof(argv[2]), worst = grid_worst(tol) * 206264.80624709636;
        char what[120];
        snprintf(what, sizeof what, "tolerance %g: the grid within 1e-5 arcsec of DOP853 at 1e-15 over 30 days", tol);
        check(worst <= 1e-5, what, worst);
        return n_failed != 0;
    }
    DriftField two, six;
    drift_field_init(&two, 0.012, -0.007, 0.009, 0.011, 0.71);
    const double m1[DRIFT_HARMONICS] = {0.012, -0.007, 0.0041, -0.0023, 0.0017, -0.0011};
    const double m2[DRIFT_HARMONICS] = {-0.009, 0.011, -0.0032, 0.0027, -0.0014, 0.0012};
    drift_field_init(&six, m1[0], m1[1], m2[0], m2[1], -0.45);
    drift_field_set_harmonics(&six, m1, m2);
    char what[200];

    /* the truncation of a step is ~tol on |K| = 1, and its derivative ~tol / h */
    const double residual_two = equation_residual(&two, 0.65, 0.3, 1e-12);
    check(residual_two <= 1e-9, "two harmonics: the series' derivative is drift_rhs within 1e-9 (relative)",
          residual_two);
    const double residual_six = equation_residual(&six, 2.2, 1.0, 1e-12);
    check(residual_six <= 1e-9, "six harmonics: the series' derivative is drift_rhs within 1e-9 (relative)",
          residual_six);

    const struct {
        const DriftField *field;
        double rho0, sigma0, tol, bound;
        const char *what;
    } cases[4] = {{&two, 0.65, 0.3, 1e-12, 1e-11, "two harmonics, tolerance 1e-12"},
                  {&two, 3.1, -1.2, 1e-9, 2e-8, "two harmonics 2 deg from the lower pole, tolerance 1e-9"},
                  {&six, 0.4, 2.0, 1e-12, 1e-11, "six harmonics, tolerance 1e-12"},
                  {&six, 1.6, 0.0, 1e-14, 1e-13, "six harmonics, tolerance 1e-14"}};
    for (int c = 0; c < 4; c++) {
        const double e = versus_dop853(cases[c].field, cases[c].rho0, cases[c].sigma0, cases[c].tol, 30);
        snprintf(what, sizeof what, "propagator = DOP853 at 1e-15 within %.0e rad over 30 days, %s",
                 cases[c].bound, cases[c].what);
        check(e <= cases[c].bound, what, e);
    }
    const double loose = versus_dop853(&two, 0.65, 0.3, 1e-8, 30), tight = versus_dop853(&two, 0.65, 0.3, 1e-11, 30);
    check(tight < loose / 30.0, "three decades of tolerance cut the error thirtyfold at least", loose / tight);

    static double plain[72][3], fine[72][3], stopped[72][3], fine_stopped[72][3], copied[72][3];
    const int ok = hourly(&six, 0, 0, 0, plain) == 0 && hourly(&six, 1, 0, 0, fine) == 0 &&
                   hourly(&six, 0, 1, 0, stopped) == 0 && hourly(&six, 1, 1, 0, fine_stopped) == 0 &&
                   hourly(&six, 1, 0, 1, copied) == 0;
    check(ok, "every sample succeeds", ok);
    check(largest_difference(plain, fine) == 0.0, "samples between the hours change no bit of the hourly axes",
          largest_difference(plain, fine));
    check(largest_difference(stopped, fine_stopped) == 0.0, "... nor with stops every 5 hours",
          largest_difference(stopped, fine_stopped));
    check(largest_difference(plain, copied) == 0.0, "a copy of the state carries on with the same bits",
          largest_difference(plain, copied));
    check(largest_difference(plain, stopped) <= 1e-11, "stops every 5 hours change the axes within 1e-11",
          largest_difference(plain, stopped));

    /* a stop inside a step is reached exactly; a field set there is used from there on */
    DriftPropagator p;
    AxisSample a;
    drift_propagator_init(&p, &two, 0.65, 0.3, 1e-12);
    const double stop = 0.123456789;
    drift_propagator_set_stop(&p, stop);
    drift_propagator_sample(&p, stop, &a);
    check(drift_propagator_time(&p) == stop, "a stop inside the first step is reached exactly",
          drift_propagator_time(&p) - stop);
    check(drift_propagator_set_field(&p, &six) == DOP853_OK, "a field is accepted at the stop", 0.0);
    drift_propagator_set_stop(&p, HUGE_VAL);
    check(drift_propagator_sample(&p, 0.1, &a) == DOP853_BAD_ARGUMENT, "a sample before the field's start is refused",
          0.0);
    DriftTaylor t = p.taylor; /* the integrator at the stop */
    for (int i = 1; i <= 48; i++) {
        const double tau = stop + HOUR_TAU * i;
        double k[3];
        drift_propagator_sample(&p, tau, &a);
        while (t.t < tau) drift_taylor_step(&t, &six);
        drift_taylor_dense(&t, tau, k);
        normalize3(k);
        if (i == 48) {
            const double e = great_circle_angle(k, a.k);
            check(e == 0.0, "after the stop: steps on the new field from the stop, bit for bit", e);
        }
    }
    printf("%d failed\n", n_failed);
    return n_failed != 0;
}
