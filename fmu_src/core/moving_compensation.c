/*
 * Methods 1, 2, 3 of the compensator on a moving base (compensation.h, moving-base.md; the
 * derivation and what it neglects: tools/derive_moving.py).
 *
 * The averaged axis K is a unit 3-vector stepped by DOP853 from one communication point to
 * the next with the parameters of that step (phi linear in tau, r and s held):
 *   K' = Omega(K3) z x K + W(K3) K x (z x K),
 *   second:  Omega, W = (1/r) [Omega, W of second_order_terms.h for the coefficients r s m]
 *            = s A1 + r s^2 A2;
 *   first, improved: Omega = s (m11 sin phi - m12 (3 sin^2 phi - 1) K3), W = s (m21 sin phi -
 *            m22 (3 sin^2 phi - 1) K3), the first order of (3.1).
 * The predicted axis at the phase theta of the vertical (the periodic terms at the step's phi,
 * r, s: the re-anchoring below carries their change, -(dU/dphi) phi' at first order):
 *   first:    K;
 *   improved: the printed (3.2)+(3.4) for r s m with tau -> theta (improved_periodic_axis);
 *   second:   R3(theta) (Kt + U~1 + U~2)(Kt) / |.|, Kt = R3(-theta) K, U~ for r s m.
 * Re-anchoring at a new step: K solves k(K; new) = k(K_old; old), the new parameters at the
 * measured phase, the old ones at the phase the last prediction had, so that the prediction
 * does not jump when phi, r, s or the phase change (the vertical is learnt, the axis is not
 * moved). Solved to convergence (a contraction of factor m / sin(rho)): a single step
 * K + k(K; old) - k(K; new) leaves a jump (dU/dK)(dU/dphi) dphi per step that sums to a secular
 * drift of order m^2 phi' (tools/derive_moving.py, claim 4).
 * Plain data (memcpy-able), no globals, no allocation.
 */
#include <math.h>
#include <string.h>

#include "compensation.h"
#include "drift_field.h"
#include "second_order_terms.h"
#include "vehicle_route.h" /* WGS-84 */

#define MC_MAX_STEP 1.0 /* tau: the averaged rate changes with phi over a step */
#define MC_MAX_STEPS_PER_CALL 1000000L
#define MC_INVERSION_MAX_ITER 100
#define MC_INVERSION_TOL 1e-16

static int unit_checked(double v[3]) {
    const double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 0.0) || !isfinite(n)) return 0;
    for (int i = 0; i < 3; i++) v[i] /= n;
    return 1;
}

static int vertical_finite(const MovingVertical *v) {
    return isfinite(v->tau) && isfinite(v->latitude) && isfinite(v->latitude_rate) && isfinite(v->phase) &&
           isfinite(v->phase_rate) && v->phase_rate > 0.0 && isfinite(v->scale) && v->scale >= 0.0;
}

/* The coefficients p[6] of second_order_terms.h for r s m at phi. */
static void scaled_coefficients(const double m[4], const MovingVertical *v, double latitude, double p[6]) {
    const double factor = v->scale / v->phase_rate;
    for (int i = 0; i < 4; i++) p[i] = factor * m[i];
    p[4] = sin(latitude);
    p[5] = cos(latitude);
}

static void averaged_rhs(double tau, const double *K, double *dK, const void *ctx) {
    const MovingCompensator *mc = (const MovingCompensator *)ctx;
    const double latitude = mc->v.latitude + mc->v.latitude_rate * (tau - mc->v.tau);
    const double mu = K[2];
    double omega, w;
    if (mc->method == 3) {
        double p[6];
        scaled_coefficients(mc->m, &mc->v, latitude, p);
        omega = ng_avg2_omega(p, mu) * mc->v.phase_rate;
        w = ng_avg2_w(p, mu) * mc->v.phase_rate;
    } else {
        const double sl = sin(latitude), q = 3.0 * sl * sl - 1.0, s = mc->v.scale;
        omega = s * (mc->m[0] * sl - mc->m[1] * q * mu);
        w = s * (mc->m[2] * sl - mc->m[3] * q * mu);
    }
    /* Omega z x K + W (z |K|^2 - K K3): tangent to the sphere of K */
    dK[0] = -omega * K[1] - w * mu * K[0];
    dK[1] = omega * K[0] - w * mu * K[1];
    dK[2] = w * (K[0] * K[0] + K[1] * K[1]);
}

/* The predicted axis from K (azimuth sigma_bar) at the phase theta with the parameters v
 * (and ucoef for method 3); sigma near reference. */
static void predict(const MovingCompensator *mc, const MovingVertical *v, const double *ucoef, const double K[3],
                    double sigma_bar, double theta, double reference, double k[3], double *sigma) {
    if (mc->method == 2) {
        const double factor = v->scale / v->phase_rate;
        double m[4];
        for (int i = 0; i < 4; i++) m[i] = factor * mc->m[i];
        improved_periodic_axis(m, v->latitude, K[2], hypot(K[0], K[1]), sigma_bar, theta, 0, k, sigma);
        return;
    }
    if (mc->method == 3) {
        const double ct = cos(theta), st = sin(theta);
        const double Kt[3] = {ct * K[0] + st * K[1], -st * K[0] + ct * K[1], K[2]};
        double u[3], w[3];
        ng_avg2_u_eval(ucoef, Kt, u);
        for (int i = 0; i < 3; i++) w[i] = Kt[i] + u[i];
        if (!unit_checked(w))
            for (int i = 0; i < 3; i++) w[i] = Kt[i];
        k[0] = ct * w[0] - st * w[1];
        k[1] = st * w[0] + ct * w[1];
        k[2] = w[2];
    } else {
        for (int i = 0; i < 3; i++) k[i] = K[i];
    }
    *sigma = axis_azimuth_near(k, reference);
}

/* K <- (K + target - k(K)) / |.| from the current K until k(K) = target for the parameters v
 * (and ucoef) at the phase theta: a contraction of factor about m / sin(rho). */
static void anchor(MovingCompensator *mc, const MovingVertical *v, const double *ucoef, const double target[3],
                   double theta) {
    double previous = HUGE_VAL;
    for (int it = 0; it < MC_INVERSION_MAX_ITER; it++) {
        double pred[3], next[3], sg;
        predict(mc, v, ucoef, mc->K, mc->sigma_bar, theta, mc->sigma_bar, pred, &sg);
        for (int i = 0; i < 3; i++) next[i] = mc->K[i] + (target[i] - pred[i]);
        if (!unit_checked(next)) break;
        double change = 0.0;
        for (int i = 0; i < 3; i++) change = fmax(change, fabs(next[i] - mc->K[i]));
        for (int i = 0; i < 3; i++) mc->K[i] = next[i];
        mc->sigma_bar = axis_azimuth_near(mc->K, mc->sigma_bar);
        if (change <= MC_INVERSION_TOL || (change <= 1e-14 && change >= previous)) break;
        previous = change;
    }
}

/* K from tau_K to tau with the averaged equation of the current step. */
static Dop853Status advance(MovingCompensator *mc, double tau) {
    if (!(tau >= mc->tau_K) || !isfinite(tau)) return DOP853_BAD_ARGUMENT;
    if (tau == mc->tau_K) return DOP853_OK;
    if (tau - mc->tau_K > (double)MC_MAX_STEPS_PER_CALL * MC_MAX_STEP) return DOP853_TOO_MANY_STEPS;
    Dop853 ode;
    Dop853Status status =
        dop853_init(&ode, 3, mc->tau_K, mc->K, mc->tolerance, mc->tolerance, MC_MAX_STEP, averaged_rhs, mc);
    if (status != DOP853_OK) return status;
    dop853_set_stop(&ode, tau);
    for (long steps = 0; ode.t < tau; steps++) {
        if (steps >= MC_MAX_STEPS_PER_CALL) return DOP853_TOO_MANY_STEPS;
        status = dop853_step(&ode, averaged_rhs, mc);
        if (status != DOP853_OK) return status;
    }
    double K[3] = {ode.y[0], ode.y[1], ode.y[2]};
    if (!unit_checked(K)) return DOP853_BAD_ARGUMENT;
    for (int i = 0; i < 3; i++) mc->K[i] = K[i];
    mc->tau_K = tau;
    mc->sigma_bar = axis_azimuth_near(K, mc->sigma_bar);
    return DOP853_OK;
}

void wgs84_radii(double latitude, double *n, double *m) {
    const double sl = sin(latitude), w = 1.0 - WGS84_E2 * sl * sl;
    *n = WGS84_A / sqrt(w);
    *m = WGS84_A * (1.0 - WGS84_E2) / (w * sqrt(w));
}

void navigation_specific_force(double latitude, double v_north, double v_east, double earth_rate,
                               double *tilt_north, double *tilt_east, double *magnitude) {
    const double sl = sin(latitude), cl = cos(latitude), tl = sl / cl;
    double n, m;
    wgs84_radii(latitude, &n, &m);
    /* Somigliana's normal gravity at height 0 (moving-base.md) */
    const double gamma = 9.7803253359 * (1.0 + 0.00193185265241 * sl * sl) / sqrt(1.0 - WGS84_E2 * sl * sl);
    const double u2 = 2.0 * earth_rate;
    /* r'' of the loxodrome (the turn of the local frame) plus Coriolis, north, east, up */
    const double f_north = u2 * sl * v_east + v_east * v_east * tl / n;
    const double f_east = -u2 * sl * v_north - v_north * v_east * tl / n;
    const double f_up = gamma - u2 * cl * v_east - (v_north * v_north / m + v_east * v_east / n);
    *tilt_north = atan2(f_north, f_up);
    *tilt_east = atan2(f_east, f_up);
    *magnitude = sqrt(f_north * f_north + f_east * f_east + f_up * f_up);
}

Dop853Status moving_compensator_init(MovingCompensator *mc, int method, const DriftEstimate *p,
                                     const MovingVertical *v0, double tolerance) {
    memset(mc, 0, sizeof *mc);
    mc->method = method;
    mc->m[0] = p->m11;
    mc->m[1] = p->m12;
    mc->m[2] = p->m21;
    mc->m[3] = p->m22;
    mc->v = *v0;
    mc->tolerance = tolerance;
    mc->tau_K = v0->tau;
    mc->tau_last = v0->tau;
    mc->sigma_last = p->sigma0;
    mc->sigma_bar = p->sigma0;
    axis_from_angles(p->rho0, p->sigma0, mc->K);
    if (method < 1 || method > 3 || !vertical_finite(v0) || !isfinite(p->m11) || !isfinite(p->m12) ||
        !isfinite(p->m21) || !isfinite(p->m22) || !isfinite(p->rho0) || !isfinite(p->sigma0) ||
        !(tolerance > 0.0) || !isfinite(tolerance)) {
        mc->tau_last = HUGE_VAL; /* every axis call fails */
        return DOP853_BAD_ARGUMENT;
    }
    if (method == 3) {
        double c[6];
        scaled_coefficients(mc->m, v0, v0->latitude, c);
        ng_avg2_u_coefficients(c, mc->ucoef);
    }
    if (method == 1) return DOP853_OK;
    /* K0 with k(K0) = k0, from K = k0 */
    double k0[3];
    for (int i = 0; i < 3; i++) k0[i] = mc->K[i];
    anchor(mc, &mc->v, mc->ucoef, k0, v0->phase);
    return DOP853_OK;
}

Dop853Status moving_compensator_set_vertical(MovingCompensator *mc, const MovingVertical *v) {
    if (!vertical_finite(v) || !(v->tau >= mc->tau_last)) return DOP853_BAD_ARGUMENT;
    const Dop853Status status = advance(mc, v->tau);
    if (status != DOP853_OK) return status;
    double ucoef[NG_AVG2_U_NCOEF] = {0};
    if (mc->method == 3) {
        double c[6];
        scaled_coefficients(mc->m, v, v->latitude, c);
        ng_avg2_u_coefficients(c, ucoef);
    }
    if (mc->method != 1) {
        /* the last prediction (at the phase it had), which the new parameters must reproduce */
        const double theta_old = mc->v.phase + mc->v.phase_rate * (v->tau - mc->v.tau);
        double before[3], s1;
        predict(mc, &mc->v, mc->ucoef, mc->K, mc->sigma_bar, theta_old, mc->sigma_bar, before, &s1);
        anchor(mc, v, ucoef, before, v->phase);
    }
    mc->v = *v;
    memcpy(mc->ucoef, ucoef, sizeof ucoef);
    return DOP853_OK;
}

Dop853Status moving_compensator_axis(MovingCompensator *mc, double tau, double k[3], double *sigma) {
    if (!isfinite(tau) || !(tau >= mc->tau_last) || !(tau >= mc->v.tau)) return DOP853_BAD_ARGUMENT;
    const Dop853Status status = advance(mc, tau);
    if (status != DOP853_OK) return status;
    const double theta = mc->v.phase + mc->v.phase_rate * (tau - mc->v.tau);
    predict(mc, &mc->v, mc->ucoef, mc->K, mc->sigma_bar, theta, mc->sigma_last, k, sigma);
    mc->sigma_last = *sigma;
    mc->tau_last = tau;
    return DOP853_OK;
}
