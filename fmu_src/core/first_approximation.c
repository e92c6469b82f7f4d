/*
 * Methods 1 and 2 of the compensator (model.md sections 3-4): the first approximation
 * (3.1) in closed form and the paper's improved first approximation (3.1)+(3.2)+(3.4).
 *
 * A scalar port of ngfmu/compensation.py (_closed_form_mu, _solve_interior,
 * _solve_exterior, _integral_exterior, _newton, first_approximation,
 * improved_first_approximation), operation for operation where that matters for the
 * rounding, so that both agree to ~1e-14 relative, with four corrections where
 * compensation.py is wrong or inaccurate (each explained at its place):
 * - the safeguarded Newton also bisects when Newton converges slowly (newton);
 * - sigma-bar past the pole cap |z| = Z_MAX (solve_interior, solve_exterior);
 * - dz in relative precision for the interior case (solve_interior);
 * - tau = 0 returns the initial values exactly (first_approximation_eval).
 *
 * (3.1): mu' = (1 - mu^2)(a - b mu), a = f1mu, b = f2mu, mu(0) = cos rho0. With
 * z = atanh(mu) (mu = tanh z, nu = 1/cosh z: regular up to the poles z = +-inf):
 * z' = g(z) = a - b tanh z, and tau = int_{z0}^{z} dz/g is elementary. The root z(tau)
 * is found by Newton's method safeguarded by bisection on a bracket known in advance,
 * at most NEWTON_MAX_ITER steps: O(1) per call, no integrator, no allocation, no state.
 *
 * |a| < |b| (equilibrium z* = atanh(a/b)), d = z* - z, solved in w = ln|d|:
 *   tau = dz/(a + b) - b E/((b - a)(b + a))   (z0 < z*),
 *   tau = dz/(a - b) - b E/((b - a)(b + a))   (z0 > z*),
 *   E = ln(1 - exp(-2|d|)) - ln(1 - exp(-2|d0|)), dz = z - z0.
 * |a| >= |b| (no interior equilibrium), p = a - b, q = a + b (same sign), solved in dz:
 *   tau = dz/q + (b/(pq)) ln((p e^{2z} + q)/(p e^{2z0} + q))   (|p| <= |q|),
 *   tau = dz/p + (b/(pq)) ln((p + q e^{-2z})/(p + q e^{-2z0}))  (otherwise),
 *   written with log1p(x)/x so that p -> 0 (or q -> 0) stays regular.
 * int_0^tau mu = (a tau - dz)/b (|b| >= |a|/2), else (b dz + a Lambda)/(a^2 - b^2),
 * Lambda = ln((a cosh z - b sinh z)/(a cosh z0 - b sinh z0)).
 * sigma-bar = sigma0 + f1sigma tau - f2sigma int_0^tau mu-bar.
 *
 * Conventions shared with compensation.py: |z| is kept <= Z_MAX = 300 (nu >= 1/cosh 300,
 * about 1e-130, the pole to machine precision); an axis that starts closer to a pole than
 * that is on the pole and stays there (mu-bar = +-1, nu-bar = sin rho0). tau < 0 is
 * accepted too: mu(-t; a, b) = mu(t; -a, -b). At tau = 0 the initial values are returned
 * exactly (cos rho0, sin rho0, sigma0). rho0 is meant to lie in [0, pi]; outside, the axis
 * axis_from_angles(rho0, sigma0) is used: mu0 = cos rho0, nu0 = |sin rho0| and the azimuth
 * sigma0 + pi where sin rho0 < 0.
 *
 * Method 2 near the poles: see improved_first_approximation_axis.
 */
#include <math.h>
#include <string.h>

#include "compensation.h"

#define Z_MAX 300.0
#define NEWTON_MAX_ITER 200
#define NEWTON_TINY (4.0 * 2.220446049250313e-16) /* 4 eps, as in compensation._newton */
#define PI_ 3.14159265358979323846

/* ---- small helpers (numpy semantics where compensation.py uses numpy) ---------------- */

static double min2(double x, double y) { return x < y ? x : y; }
static double max2(double x, double y) { return x > y ? x : y; }

/* numpy.logaddexp: log(exp(x) + exp(y)) without overflow, -inf aware. */
static double log_add_exp(double x, double y) {
    if (x == y) return x + 0.69314718055994530942; /* also -inf + -inf */
    const double t = x - y;
    if (t > 0) return x + log1p(exp(-t));
    if (t <= 0) return y + log1p(exp(t));
    return t; /* NaN */
}

static double log_abs(double x) { return x != 0.0 ? log(fabs(x)) : -HUGE_VAL; }

/* log1p(x)/x with the limit 1 at x = 0. */
static double log1p_ratio(double x) { return x != 0.0 ? log1p(x) / x : 1.0; }

/* ---- safeguarded Newton ------------------------------------------------------------ */

typedef void (*RootFunction)(const void *ctx, double x, double *value, double *derivative);

/* Solve phi(x) = target for x in [lo, hi] (phi monotone there): Newton's method, with a
 * bisection step whenever the Newton step leaves the bracket or is not at least half the
 * step before last (Numerical Recipes' rtsafe rule). compensation._newton bisects only in
 * the first case; far out on an exponential branch (|a| ~ |b|, large tau) its Newton steps
 * then stay inside the bracket but advance by ~1/2 each, and after its 200 iterations it
 * returns an unconverged root. Here every step is a bisection (the bracket halves) or at
 * most half the step before last, so the steps shrink geometrically and 4 eps is reached
 * well within NEWTON_MAX_ITER (at most 49 iterations over the tests' 1000 points). */
static double newton(RootFunction phi, const void *ctx, double target, double lo_in, double hi_in) {
    double lo = min2(lo_in, hi_in), hi = max2(lo_in, hi_in);
    double v_lo, v_hi, der;
    phi(ctx, hi, &v_hi, &der);
    phi(ctx, lo, &v_lo, &der);
    const int increasing = v_hi >= v_lo;
    double x = 0.5 * (lo + hi);
    double dx = hi - lo, dx_old = dx;
    for (int it = 0; it < NEWTON_MAX_ITER; it++) {
        double val;
        phi(ctx, x, &val, &der);
        const double res = val - target;
        const int above = increasing ? res > 0 : res < 0;
        if (above)
            hi = x;
        else
            lo = x;
        double xn = 0.5 * (lo + hi);
        if (der != 0.0) {
            const double step = res / der;
            const double xs = x - step;
            if (isfinite(xs) && xs >= lo && xs <= hi && fabs(step) <= 0.5 * dx_old) xn = xs;
        }
        dx_old = dx;
        dx = fabs(xn - x);
        const double tol = NEWTON_TINY * max2(1.0, fabs(xn));
        const int done = dx <= tol || res == 0 || hi - lo <= tol;
        x = xn;
        if (done) break;
    }
    return x;
}

/* ---- |a| < |b|: interior equilibrium ----------------------------------------------- */

typedef struct {
    double b, z0, sd, ad0, den, lin, one_m_x0, log_e0, x0, cosh_zs;
} Interior;

/* tau(w) and dtau/dw, w = ln|z* - z| (compensation._solve_interior.phi). */
static void interior_phi(const void *ctx, double w, double *value, double *derivative) {
    const Interior *c = (const Interior *)ctx;
    const double ad = exp(w);
    const double dz = c->sd * (c->ad0 - ad);
    double e;
    if (ad < 0.35)
        e = log(-expm1(-2.0 * ad)) - c->log_e0;
    else
        e = log1p(-c->x0 * expm1(2.0 * (c->ad0 - ad)) / c->one_m_x0);
    *value = c->lin * dz - c->b * e / c->den;
    /* dtau/dw = -d/g(z), g(z) = b sinh(d)/(cosh z* cosh z) */
    const double ratio = ad < 1e-4 ? 1.0 - ad * ad / 6.0 : ad / sinh(min2(ad, 700.0));
    const double z = max2(-700.0, min2(700.0, c->z0 + dz));
    *derivative = -ratio * c->cosh_zs * cosh(z) / c->b;
}

/* tau as a function of dz itself, accurate for |d| >= |d0|/2: there
 * E = log1p(-x0 expm1(2 (|d0| - |d|))/(1 - x0)) and |d0| - |d| = sd dz exactly. */
static double interior_tau_of_dz(const Interior *c, double dz) {
    const double e = log1p(-c->x0 * expm1(2.0 * c->sd * dz) / c->one_m_x0);
    return c->lin * dz - c->b * e / c->den;
}

/*
 * dz = z(tau) - z0 and int_0^tau mu for |a| < |b|. As compensation._solve_interior, and
 * two additions (both only change results where compensation.py is inaccurate):
 * - dz = sd (|d0| - e^w) carries an absolute error ~ eps |d0| from the w-parametrisation,
 *   which int mu = (a tau - dz)/b divides by b: sigma-bar errors up to ~1e-10 for
 *   |f2mu| ~ 1e-8. Where |d| >= |d0|/2 (dz not small against d0) a few Newton steps on
 *   tau(dz) = tau in dz itself restore the relative accuracy of dz.
 * - In the repelling case the solution stops at |z| = Z_MAX (the pole to machine
 *   precision, tau >= tau_cap); from there on mu-bar = -+1, so int mu grows as -+(tau - tau_cap)
 *   (compensation.py keeps using (a tau - dz)/b with the frozen dz: a wrong sigma-bar).
 */
static double solve_interior(double a, double b, double z0, double tau, double *integral) {
    const double zs = 0.5 * log((b + a) / (b - a)); /* atanh(a/b), accurate for |a/b| -> 1 */
    const double d0 = zs - z0;
    if (d0 == 0.0) {
        *integral = a * tau / b;
        return 0.0;
    }
    Interior c;
    c.b = b;
    c.z0 = z0;
    c.sd = d0 > 0 ? 1.0 : -1.0;
    c.ad0 = fabs(d0);
    c.den = (b - a) * (b + a);
    c.lin = c.sd > 0 ? 1.0 / (a + b) : 1.0 / (a - b);
    c.one_m_x0 = -expm1(-2.0 * c.ad0);
    c.log_e0 = log(c.one_m_x0);
    c.x0 = exp(-2.0 * c.ad0);
    c.cosh_zs = fabs(b) / sqrt(c.den);
    const double w0 = log(c.ad0);
    double lo, hi;
    if (b > 0) { /* attracting: |d| decreases; |dtau/dw| between kmin and kmax */
        const double kmin = (c.ad0 > 1e-8 ? c.ad0 / sinh(c.ad0) : 1.0) * c.cosh_zs / b;
        const double kmax = c.cosh_zs * max2(cosh(z0), c.cosh_zs) / b;
        lo = max2(w0 - tau / kmin, -700.0);
        hi = max2(w0 - tau / kmax, lo);
    } else { /* repelling: motion to -sd * inf, |dz| between |g0| tau and |g_lim| tau */
        const double g0 = a - b * tanh(z0);
        const double glim = c.sd < 0 ? a - b : a + b;
        const double room = max2(Z_MAX + c.sd * z0, 0.0);
        const double dz_cap = -c.sd * room;
        const double tau_cap = room > 0.0 ? interior_tau_of_dz(&c, dz_cap) : 0.0;
        if (tau >= tau_cap) { /* at z = -+Z_MAX, the pole */
            *integral = (a * tau_cap - dz_cap) / b - c.sd * (tau - tau_cap);
            return dz_cap;
        }
        lo = log(c.ad0 + min2(fabs(g0) * tau, room));
        hi = log(c.ad0 + min2(fabs(glim) * tau, room));
    }
    const double w = newton(interior_phi, &c, tau, lo, hi);
    const double ad = exp(w);
    double dz = c.sd * (c.ad0 - ad);
    if (ad >= 0.5 * c.ad0) {
        for (int it = 0; it < 4; it++) {
            const double adn = c.ad0 - c.sd * dz;
            /* g(z) = b sinh(d)/(cosh z* cosh z), d = sd |d| */
            const double g = c.sd * b * sinh(adn) / (c.cosh_zs * cosh(z0 + dz));
            const double step = (interior_tau_of_dz(&c, dz) - tau) * g;
            if (!isfinite(step) || fabs(step) > 1e-10 * (c.ad0 + fabs(dz))) break;
            dz -= step;
            if (fabs(step) <= 2.220446049250313e-16 * fabs(dz)) break;
        }
    }
    *integral = (a * tau - dz) / b;
    return dz;
}

/* ---- |a| >= |b|: no interior equilibrium -------------------------------------------- */

typedef struct {
    double b, p, q, z0, lp, lq, ez0, den, small, big, l0, sgn2;
    int use_p;
} Exterior;

/* g(z) = a - b tanh z = (p e^z + q e^-z)/(e^z + e^-z) without overflow. */
static double g_of_z(double p, double q, double z) {
    const double e2 = exp(-2.0 * fabs(z));
    return z >= 0 ? (p + q * e2) / (1.0 + e2) : (p * e2 + q) / (e2 + 1.0);
}

/* tau(dz) and dtau/d(dz) (compensation._solve_exterior.phi). */
static void exterior_phi(const void *ctx, double dz, double *value, double *derivative) {
    const Exterior *c = (const Exterior *)ctx;
    const double r = c->ez0 * expm1(c->sgn2 * dz) / c->den;
    const double x = c->small * r;
    const double z = c->z0 + dz;
    double ratio; /* (log-ratio)/small, regular as small -> 0 */
    if (fabs(x) <= 0.5) {
        ratio = r * log1p_ratio(x);
    } else {
        const double lr = (c->use_p ? log_add_exp(c->lp + 2.0 * z, c->lq) : log_add_exp(c->lp, c->lq - 2.0 * z)) -
                          c->l0;
        ratio = lr / (c->small != 0.0 ? c->small : 1.0);
    }
    *value = dz / c->big + (c->b / c->big) * ratio;
    *derivative = 1.0 / g_of_z(c->p, c->q, z);
}

/* int_0^tau mu = (b dz + a Lambda)/(a^2 - b^2) for |b| < |a|/2. */
static double integral_exterior(double a, double b, double z0, double dz) {
    const double p = a - b, q = a + b;
    double x;
    if (z0 >= 0) {
        const double s0 = exp(-2.0 * z0);
        x = (p * expm1(dz) + q * s0 * expm1(-dz)) / (p + q * s0);
    } else {
        const double y0 = exp(2.0 * z0);
        x = (p * y0 * expm1(dz) + q * expm1(-dz)) / (p * y0 + q);
    }
    double lam;
    if (fabs(x) <= 0.5) {
        lam = log1p(x);
    } else {
        const double lp = log_abs(p), lq = log_abs(q), z = z0 + dz;
        lam = log_add_exp(lp + z, lq - z) - log_add_exp(lp + z0, lq - z0);
    }
    return (b * dz + a * lam) / (p * q);
}

/* int_0^tau mu for |a| >= |b| from tau and dz (compensation._closed_form_mu). */
static double exterior_integral(double a, double b, double z0, double tau, double dz) {
    return fabs(b) >= 0.5 * fabs(a) ? (a * tau - dz) / b : integral_exterior(a, b, z0, dz);
}

/*
 * dz = z(tau) - z0 and int_0^tau mu for |a| >= |b|, a != 0 (compensation._solve_exterior).
 * The solution stops at |z| = Z_MAX (the pole to machine precision, from tau_cap on); from
 * there on mu-bar = +-1 and int mu grows as +-(tau - tau_cap) (compensation.py evaluates its
 * int mu with the frozen dz instead: a wrong sigma-bar once the cap is reached).
 */
static double solve_exterior(double a, double b, double z0, double tau, double *integral) {
    Exterior c;
    c.b = b;
    c.p = a - b;
    c.q = a + b;
    c.z0 = z0;
    const double direction = a > 0 ? 1.0 : -1.0;
    c.use_p = fabs(c.p) <= fabs(c.q);
    c.lp = log_abs(c.p);
    c.lq = log_abs(c.q);
    if (c.use_p) { /* ln((p e^{2z} + q)/(p e^{2z0} + q)) = log1p(p r) */
        c.ez0 = exp(2.0 * z0);
        c.den = c.p * c.ez0 + c.q;
        c.small = c.p;
        c.big = c.q;
        c.l0 = log_add_exp(c.lp + 2.0 * z0, c.lq);
    } else { /* ln((p + q e^{-2z})/(p + q e^{-2z0})) = log1p(q r) */
        c.ez0 = exp(-2.0 * z0);
        c.den = c.p + c.q * c.ez0;
        c.small = c.q;
        c.big = c.p;
        c.l0 = log_add_exp(c.lp, c.lq - 2.0 * z0);
    }
    c.sgn2 = c.use_p ? 2.0 : -2.0;
    const double g0 = a - b * tanh(z0);
    const double glim = direction > 0 ? c.p : c.q;
    const double room = max2(Z_MAX - direction * z0, 0.0);
    const double dz_cap = direction * room;
    double tau_cap = 0.0, unused;
    if (room > 0.0) exterior_phi(&c, dz_cap, &tau_cap, &unused);
    if (tau >= tau_cap) { /* at z = +-Z_MAX, the pole */
        *integral = exterior_integral(a, b, z0, tau_cap, dz_cap) + direction * (tau - tau_cap);
        return dz_cap;
    }
    const double r1 = min2(fabs(g0) * tau, room);
    const double r2 = min2(fabs(glim) * tau, room);
    const double dz = newton(exterior_phi, &c, tau, direction * min2(r1, r2), direction * max2(r1, r2));
    *integral = exterior_integral(a, b, z0, tau, dz);
    return dz;
}

/* ---- the closed form ------------------------------------------------------------------ */

/* mu-bar, nu-bar and int_0^tau mu-bar at tau >= 0 for mu' = (1 - mu^2)(a - b mu). */
static void closed_form_mu(double a, double b, double mu0, double nu0, double z0, int on_pole, double tau,
                           double *mu, double *nu, double *integral) {
    if (on_pole) {
        const double sgn = mu0 > 0 ? 1.0 : -1.0;
        *mu = sgn;
        *nu = nu0;
        *integral = sgn * tau;
        return;
    }
    if (a - b * tanh(z0) == 0.0 || (a == 0.0 && b == 0.0)) {
        *mu = mu0;
        *nu = nu0;
        *integral = mu0 * tau;
        return;
    }
    const double dz = fabs(a) < fabs(b) ? solve_interior(a, b, z0, tau, integral)
                                        : solve_exterior(a, b, z0, tau, integral);
    const double z = z0 + dz;
    *mu = tanh(z);
    *nu = 1.0 / cosh(z);
}

/* ---- the API -------------------------------------------------------------------------- */

void first_approximation_init(FirstApproximation *fa, const DriftEstimate *p) {
    fa->p = *p;
    const double s = sin(p->latitude);
    const double q = 3.0 * s * s - 1.0;
    fa->f1mu = p->m21 * s;
    fa->f2mu = p->m22 * q;
    fa->f1sigma = p->m11 * s;
    fa->f2sigma = p->m12 * q;
    const double mu0 = cos(p->rho0), nu0 = fabs(sin(p->rho0));
    fa->on_pole = nu0 == 0.0 || fabs(mu0 / nu0) > sinh(Z_MAX);
    fa->z0 = fa->on_pole ? (mu0 > 0 ? HUGE_VAL : -HUGE_VAL) : asinh(mu0 / nu0);
    fa->harmonics = drift_estimate_has_harmonics(p);
    if (fa->harmonics)
        harmonic_first_init(&fa->h, p);
    else
        memset(&fa->h, 0, sizeof fa->h);
}

void first_approximation_eval(const FirstApproximation *fa, double tau, double *mu, double *nu, double *sigma) {
    if (fa->harmonics) {
        harmonic_first_eval(&fa->h, tau, mu, nu, sigma);
        return;
    }
    const double mu0 = cos(fa->p.rho0), sin_rho0 = sin(fa->p.rho0);
    const double nu0 = fabs(sin_rho0);
    const double sigma0 = sin_rho0 < 0 ? fa->p.sigma0 + PI_ : fa->p.sigma0;
    if (tau == 0.0) { /* the initial axis exactly */
        *mu = mu0;
        *nu = nu0;
        *sigma = sigma0;
        return;
    }
    double integral;
    if (tau > 0) {
        closed_form_mu(fa->f1mu, fa->f2mu, mu0, nu0, fa->z0, fa->on_pole, tau, mu, nu, &integral);
    } else { /* backwards in time: the same equation with -a, -b forwards */
        closed_form_mu(-fa->f1mu, -fa->f2mu, mu0, nu0, fa->z0, fa->on_pole, -tau, mu, nu, &integral);
        integral = -integral;
    }
    *sigma = sigma0 + fa->f1sigma * tau - fa->f2sigma * integral;
}

int first_approximation_regime(const FirstApproximation *fa) {
    if (fa->harmonics) return fa->h.regime;
    const double f1 = fa->f1mu, f2 = fa->f2mu;
    if (fabs(f1) > fabs(f2)) return f1 > 0 ? 1 : 2;
    if (fabs(f1) < fabs(f2)) return f2 > 0 ? 3 : 4;
    return 0;
}

double first_approximation_mu_star(const FirstApproximation *fa) {
    if (fa->harmonics) return fa->h.mu_star;
    const double a = fa->f1mu, b = fa->f2mu;
    if (fabs(a) < fabs(b)) return a / b; /* regimes 3 and 4 */
    /* compensation.limit_mu without an interior equilibrium */
    const double mu0 = cos(fa->p.rho0);
    if (sin(fa->p.rho0) == 0.0 || a - b * mu0 == 0.0) return mu0;
    return a > 0 ? 1.0 : -1.0;
}

void first_approximation_axis(const FirstApproximation *fa, double tau, double k[3], double *sigma) {
    double mu, nu, sg;
    first_approximation_eval(fa, tau, &mu, &nu, &sg);
    k[0] = nu * cos(sg);
    k[1] = nu * sin(sg);
    k[2] = mu;
    *sigma = sg;
}

/*
 * Method 2, (3.1)+(3.2)+(3.4) as printed in model.md section 4, on the closed-form
 * mu-bar, nu-bar, sigma-bar: mu = mu-bar + u, sigma = sigma-bar + v, mu clipped to [-1, 1],
 * k = (nu cos sigma, nu sin sigma, mu). nu = sqrt(1 - mu^2) is evaluated as
 * sqrt(nu-bar^2 - u (2 mu-bar + u)) (the same number without the cancellation of
 * 1 - mu^2 near the poles; compensation.py loses up to sqrt(eps) there).
 *
 * The pole. v = A/nu-bar + B with A, B bounded, u = O(nu-bar): the printed formulas do not
 * move the axis by the bounded Cartesian displacement nu-bar v (that would be their
 * linearisation), they turn it about the pole by the angle v at the distance
 * nu = sqrt(nu-bar^2 - 2 mu-bar u - u^2) = O(sqrt(m nu-bar)) (or 0 where mu-bar + u
 * leaves [-1, 1]). As nu-bar -> 0 the printed axis therefore tends to the pole itself,
 * continuously (distance ~ sqrt(2 |u/nu-bar| nu-bar)), while its azimuth diverges. The
 * regular limit used here is that limit: k = (0, 0, sign mu-bar) and sigma = sigma-bar
 * (the azimuth is undefined; sigma-bar is the continuous value of (3.1)). It is used (and 1
 * returned) where the closed form has the axis on the pole (rho0 within 1/cosh(300), about
 * 1e-130, of a pole: nu-bar = sin rho0 for all tau), where nu-bar = 0, or where the 1/nu-bar
 * terms overflow. Everywhere else nu-bar >= 1/cosh(300), and the printed axis is within
 * ~1e-65 of the limit at that distance: the switch is continuous in k. The pole plus the
 * first-order Cartesian displacement U1(pole, tau) would be the limit of the linearised
 * corrections, not of the printed ones: it differs from the printed axis near the pole by
 * O(m).
 */
/* The printed axis from mu-bar, nu-bar, sigma-bar and the periodic parts u, v (pole: the
 * regular limit, see above). */
static int printed_axis(double mb, double nb, double sb, double u, double v, int pole, double k[3], double *sigma) {
    if (pole) {
        k[0] = 0.0;
        k[1] = 0.0;
        k[2] = mb >= 0 ? 1.0 : -1.0;
        *sigma = sb;
        return 1;
    }
    const double mu = max2(-1.0, min2(1.0, mb + u));
    const double nu = sqrt(max2(0.0, nb * nb - u * (2.0 * mb + u)));
    const double sg = sb + v;
    k[0] = nu * cos(sg);
    k[1] = nu * sin(sg);
    k[2] = mu;
    *sigma = sg;
    return 0;
}

int improved_periodic_axis(const double m[4], double latitude, double mb, double nb, double sb, double tau,
                           int on_pole, double k[3], double *sigma) {
    const double m11 = m[0], m12 = m[1], m21 = m[2], m22 = m[3];
    const double s = sin(latitude), c = cos(latitude);
    const double s2p = 2.0 * s * c, c2p = c * c;
    const double th = tau - sb;
    const double c1 = cos(sb) - cos(th);
    const double c2 = (cos(2.0 * sb) - cos(2.0 * th)) / 2.0;
    const double s1 = sin(sb) + sin(th);
    const double s2 = (sin(2.0 * sb) + sin(2.0 * th)) / 2.0;
    const double u = (-m11 * nb * c * c1 + m12 * (mb * nb * s2p * c1 + nb * nb * c2p * c2) - m21 * mb * nb * c * s1 +
                      m22 * (nb * (2.0 * mb * mb - 1.0) * s2p * s1 + mb * nb * nb * c2p * s2));
    int pole = on_pole || !(nb > 0.0);
    double v = 0.0;
    if (!pole) {
        const double inv_nu = 1.0 / nb;
        v = (-m11 * mb * inv_nu * c * s1 + m12 * ((2.0 * mb * mb - 1.0) * s2p * s1 * inv_nu + mb * c2p * s2) +
             m21 * c * c1 * inv_nu - m22 * (mb * inv_nu * s2p * c1 + c2p * c2));
        pole = !isfinite(v) || !isfinite(sb + v);
    }
    return printed_axis(mb, nb, sb, u, v, pole, k, sigma);
}

int improved_first_approximation_axis(const FirstApproximation *fa, double tau, double k[3], double *sigma) {
    double mb, nb, sb;
    first_approximation_eval(fa, tau, &mb, &nb, &sb);
    if (!fa->harmonics) {
        const double m[4] = {fa->p.m11, fa->p.m12, fa->p.m21, fa->p.m22};
        return improved_periodic_axis(m, fa->p.latitude, mb, nb, sb, tau, fa->on_pole, k, sigma);
    }
    double u, v_nu2 = 0.0;
    harmonic_periodic_terms(&fa->h, mb, nb, sb, tau, &u, &v_nu2);
    int pole = fa->on_pole || !(nb > 0.0);
    double v = 0.0;
    if (!pole) {
        const double inv_nu = 1.0 / nb;
        v = v_nu2 * inv_nu * inv_nu;
        pole = !isfinite(v) || !isfinite(sb + v);
    }
    return printed_axis(mb, nb, sb, u, v, pole, k, sigma);
}
