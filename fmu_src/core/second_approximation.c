/*
 * Method 3 of the compensator: the second-order (Krylov-Bogolyubov) averaging of
 * second-order.md, zero-mean variant, in the pole-regular vector form. The C counterpart of
 * ngfmu/compensation.py (second_order_approximation, _invert_initial, _integrate_averaged);
 * the polynomials Omega, W, U~1, U~2 are generated from the sympy derivation into
 * second_order_terms.c (tools/gen_second_order_c.py).
 *
 *   K' = Omega(K3) z x K + W(K3) K x (z x K)      (averaged, |K| = 1)
 *   k  = (K + U1(K, tau) + U2(K, tau)) / |K + U1 + U2|,   U(K, tau) = R3(tau) U~(R3(-tau) K)
 *   K(0) = K0 with (K0 + U1(K0, 0) + U2(K0, 0)) / |.| = k0   (fixed-point iteration)
 *
 * The averaged equation. With K = (nu cos sigma-bar, nu sin sigma-bar, mu) it is
 * mu' = (1 - mu^2) W(mu), sigma-bar' = Omega(mu): W and Omega are quadratics in mu, so it is
 * one autonomous equation in mu and a quadrature. It is integrated by DOP853 (dense output)
 * in y = (z, psi), z = atanh(mu) = asinh(mu/nu), psi = sigma-bar - sigma_bar0:
 *
 *   z' = W(tanh z),  psi' = Omega(tanh z);   mu = tanh z, nu = 1/cosh z.
 *
 * Why this form (rather than the 3-D vector or compensation.py's (mu, nu, psi)):
 * - nu = 1/cosh z keeps its relative accuracy at any distance from a pole (the error of nu
 *   is |dz| nu, dz ~ tolerance |z|): where the averaged axis leaves a repelling pole,
 *   nu ~ nu0 exp(lambda tau) and the whole later solution depends on nu0 relatively. In
 *   (mu, nu, psi) with an absolute tolerance, nu ~ 1e-17..1e-8 is integrated with a
 *   relative error up to ~1 (compensation.py, atol = 1e-16: off by up to 1e-3 rad at
 *   latitude +-90 deg from rho0 = 0, 1e-9 from rho0 = 1e-8; see the tests);
 * - the exponential approach to / departure from a pole is linear in z, and an attracting
 *   equilibrium mu* is a constant z: the steps grow to SA_MAX_STEP there; in the 3-D form
 *   the rotation Omega z x K alone keeps the steps short forever;
 * - 2 unknowns instead of 3; |K| = 1 by construction; sigma-bar continuous.
 * Exactly on a pole (nu0 = 0: z infinite) the averaged axis is an equilibrium and stays;
 * K = (0, 0, +-1) without an integrator.
 * (mu' = (1 - mu^2)(w0 + w1 mu + w2 mu^2) also has a closed form tau(mu) by partial
 * fractions, but with up to four roots, complex pairs and near-coincident roots as
 * w2 = O(m^2) -> 0 it needs as many special cases as method 1 and an inverse by Newton for
 * every output time; the integrator's cost is amortised over the output times instead.)
 *
 * The output. From the dense output y(tau): theta = sigma-bar - tau,
 * K~ = (nu cos theta, nu sin theta, mu) = R3(-tau) K, v = K~ + U~1(K~) + U~2(K~), and
 * k = R3(tau) v / |v|. U~1 + U~2 is a polynomial in K~ whose coefficients depend on the
 * parameters only: they are computed at init (ng_avg2_u_coefficients, 124 numbers) and
 * each output evaluates 56 monomials (ng_avg2_u_eval) -- a fifth of the work of
 * ng_avg2_u1_earth + ng_avg2_u2_earth, which recompute the parameter products every call.
 * The azimuth is made continuous against the previous prediction (axis_azimuth_near).
 *
 * The inversion k0 -> K0: K <- (K + k0 - k(K, 0)) / |.|, from K = k0, until the change is
 * <= 1e-16 (as compensation._invert_initial) or at the rounding floor, at most
 * SA_INVERSION_MAX_ITER times. It contracts by a factor ~ m (most of it is U1); for large m
 * (|m| ~ 1) it may not converge: then K0 is its last iterate (finite), and the prediction at
 * tau = 0 is not k0.
 *
 * Contract: tau non-decreasing from call to call (0 <= tau after init), finite; the state
 * is plain data (memcpy-able, no pointers). No globals, no allocation.
 */
#include <math.h>
#include <string.h>

#include "compensation.h"
#include "drift_field.h"
#include "second_order_terms.h"

/* Bounds the step of the averaged equation (tau units, ~16 days): its error estimate never
 * spans months unseen, and tau + h cannot overflow. At an equilibrium the steps reach it. */
#define SA_MAX_STEP 100.0
/* Work bound of one axis call, in accepted steps (well under a second): a bound, not a hang.
 * A span longer than this many steps of SA_MAX_STEP fails at once. For |m| <= 1 and the
 * tolerances the FMU accepts a 30-day span takes a few to a few hundred steps. */
#define SA_MAX_STEPS_PER_CALL 1000000L
#define SA_INVERSION_MAX_ITER 100
#define SA_INVERSION_TOL 1e-16

/* ---- helpers ------------------------------------------------------------------------- */

/* v / |v| in place; returns 0 (v unchanged) if |v| is 0 or not finite. */
static int normalize_checked(double v[3]) {
    const double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 0.0) || !isfinite(n)) return 0;
    for (int i = 0; i < 3; i++) v[i] /= n;
    return 1;
}

/* (Kt + U~1(Kt) + U~2(Kt)) / |.| for a unit Earth-frame axis Kt; Kt itself if that is 0.
 * ucoef from ng_avg2_u_coefficients. */
static void earth_axis(const SecondApproximation *sa, const double Kt[3], double v[3]) {
    double u[3];
    if (sa->harmonics)
        hs_u(&sa->hs, Kt, u);
    else
        ng_avg2_u_eval(sa->ucoef, Kt, u);
    for (int i = 0; i < 3; i++) v[i] = Kt[i] + u[i];
    if (!normalize_checked(v)) {
        for (int i = 0; i < 3; i++) v[i] = Kt[i];
    }
}

/* y = (z, psi): z' = W(tanh z), psi' = Omega(tanh z); ctx is the coef[6] array. */
static void averaged_rhs(double tau, const double *y, double *dydt, const void *ctx) {
    const double *coef = (const double *)ctx;
    const double mu = tanh(y[0]);
    (void)tau;
    dydt[0] = ng_avg2_w(coef, mu);
    dydt[1] = ng_avg2_omega(coef, mu);
}

/* The same with the harmonics; ctx is the HarmonicSecond. */
static void harmonic_averaged_rhs(double tau, const double *y, double *dydt, const void *ctx) {
    const HarmonicSecond *hs = (const HarmonicSecond *)ctx;
    double omega, w;
    (void)tau;
    hs_rates(hs, tanh(y[0]), &omega, &w);
    dydt[0] = w;
    dydt[1] = omega;
}

/* K0 on the unit sphere with earth_axis(K0) = k0 (at tau = 0 the frames coincide). */
static void invert_initial(const SecondApproximation *sa, const double k0[3], double K[3]) {
    double previous = HUGE_VAL;
    for (int i = 0; i < 3; i++) K[i] = k0[i];
    for (int it = 0; it < SA_INVERSION_MAX_ITER; it++) {
        double pred[3], next[3];
        earth_axis(sa, K, pred);
        for (int i = 0; i < 3; i++) next[i] = K[i] + (k0[i] - pred[i]);
        if (!normalize_checked(next)) return;
        double change = 0.0;
        for (int i = 0; i < 3; i++) change = fmax(change, fabs(next[i] - K[i]));
        for (int i = 0; i < 3; i++) K[i] = next[i];
        /* converged, or at the rounding floor (the change no longer shrinks) */
        if (change <= SA_INVERSION_TOL || (change <= 1e-14 && change >= previous)) return;
        previous = change;
    }
}

/* ---- the API ------------------------------------------------------------------------- */

Dop853Status second_approximation_init(SecondApproximation *sa, const DriftEstimate *p, double tolerance) {
    memset(sa, 0, sizeof *sa); /* padding too: the state compares and copies byte-wise */
    sa->p = *p;
    if (!isfinite(p->m11) || !isfinite(p->m12) || !isfinite(p->m21) || !isfinite(p->m22) ||
        !isfinite(p->latitude) || !isfinite(p->rho0) || !isfinite(p->sigma0) || !isfinite(tolerance) ||
        !(tolerance > 0.0)) {
        sa->pole = 1.0; /* a defined state, never used: every axis call fails */
        sa->tau_last = HUGE_VAL;
        return DOP853_BAD_ARGUMENT;
    }
    sa->coef[0] = p->m11;
    sa->coef[1] = p->m12;
    sa->coef[2] = p->m21;
    sa->coef[3] = p->m22;
    sa->coef[4] = sin(p->latitude);
    sa->coef[5] = cos(p->latitude);
    sa->harmonics = drift_estimate_has_harmonics(p);
    if (sa->harmonics)
        harmonic_second_init(&sa->hs, p);
    else
        ng_avg2_u_coefficients(sa->coef, sa->ucoef);
    double k0[3];
    axis_from_angles(p->rho0, p->sigma0, k0);
    invert_initial(sa, k0, sa->K0);
    const double mu0 = sa->K0[2], nu0 = hypot(sa->K0[0], sa->K0[1]);
    sa->sigma_bar0 = nu0 > 0.0 ? atan2(sa->K0[1], sa->K0[0]) : p->sigma0;
    azimuth_anchor_start(k0, p->sigma0, &sa->anchor);
    sa->tau_last = 0.0;
    const double ratio = mu0 / nu0; /* +-inf on a pole (|mu0| = 1 there) */
    if (!isfinite(ratio)) {
        sa->pole = mu0 > 0.0 ? 1.0 : -1.0;
        return DOP853_OK;
    }
    const double y0[2] = {asinh(ratio), 0.0};
    if (sa->harmonics)
        return dop853_init(&sa->averaged, 2, 0.0, y0, tolerance, tolerance, SA_MAX_STEP, harmonic_averaged_rhs,
                           &sa->hs);
    return dop853_init(&sa->averaged, 2, 0.0, y0, tolerance, tolerance, SA_MAX_STEP, averaged_rhs, sa->coef);
}

Dop853Status second_approximation_axis(SecondApproximation *sa, double tau, double k[3], double *sigma) {
    if (!isfinite(tau) || !(tau >= sa->tau_last)) return DOP853_BAD_ARGUMENT;
    double mu, nu, theta;
    if (sa->pole != 0.0) {
        mu = sa->pole;
        nu = 0.0;
        theta = 0.0;
    } else {
        Dop853 *ode = &sa->averaged;
        Dop853Rhs rhs = sa->harmonics ? harmonic_averaged_rhs : averaged_rhs;
        const void *ctx = sa->harmonics ? (const void *)&sa->hs : (const void *)sa->coef;
        if (tau - ode->t > (double)SA_MAX_STEPS_PER_CALL * SA_MAX_STEP) return DOP853_TOO_MANY_STEPS;
        for (long steps = 0; ode->t < tau; steps++) {
            if (steps >= SA_MAX_STEPS_PER_CALL) return DOP853_TOO_MANY_STEPS;
            const Dop853Status status = dop853_step(ode, rhs, ctx);
            if (status != DOP853_OK) return status;
        }
        double y[2];
        if (tau < ode->t) dop853_prepare_dense(ode, rhs, ctx); /* lazy */
        dop853_dense(ode, tau, y);
        mu = tanh(y[0]);
        nu = 1.0 / cosh(y[0]); /* 0 beyond |z| ~ 710: the pole */
        const double r = sqrt(mu * mu + nu * nu);
        mu /= r;
        nu /= r;
        theta = (sa->sigma_bar0 + y[1]) - tau;
    }
    const double Kt[3] = {nu * cos(theta), nu * sin(theta), mu};
    double v[3];
    earth_axis(sa, Kt, v);
    const double ct = cos(tau), st = sin(tau);
    k[0] = ct * v[0] - st * v[1];
    k[1] = st * v[0] + ct * v[1];
    k[2] = v[2];
    AzimuthAnchor next;
    azimuth_anchor_next(&sa->anchor, k, &next);
    sa->anchor = next;
    if (sigma != NULL) *sigma = azimuth_anchor_sigma(&sa->anchor);
    sa->tau_last = tau;
    return DOP853_OK;
}

double second_approximation_sigma(const SecondApproximation *sa) { return azimuth_anchor_sigma(&sa->anchor); }
