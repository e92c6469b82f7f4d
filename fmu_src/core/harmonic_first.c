/*
 * Method 1 of the compensator with the higher harmonics of harmonics.md: the averaged
 * equations mu-bar' = F(mu) = (1 - mu^2) b(mu), sigma-bar' = G(mu) (b and G, of degree
 * <= 5, from the sympy derivation in harmonic_terms.c) in closed form, O(1) per output.
 *
 * Partial fractions. With the roots r_i of F (+-1 and the up to five roots of b, complex
 * ones in conjugate pairs), all simple, 1/F = sum_i R_i/(mu - r_i), R_i = 1/F'(r_i), so
 *   tau = sum_i R_i ln((mu - r_i)/(mu0 - r_i)),
 *   sigma-bar - sigma0 = int P + sum_i S_i ln((mu - r_i)/(mu0 - r_i)),  S_i = G(r_i) R_i,
 * P the polynomial part of G/F (non-zero only when deg G >= deg F). mu-bar moves
 * monotonically from mu0 to mu*, the nearest real root of F in the direction of
 * F(mu0): the other roots are never crossed, and ln((mu - r)/(mu0 - r)) = log1p(delta /
 * (mu0 - r)), delta = mu - mu0, is on the principal branch (complex r: the argument of the
 * ratio stays in (-pi, pi)). The term of the root r next to mu-bar is R (v - v0) with
 * v = ln|mu - r| the unknown: tau(v) = R (v - v0) + (bounded), nearly linear in v, solved by
 * a safeguarded Newton from v0 + tau/R (a handful of iterations). Two phases keep mu - r in
 * relative precision: r the root behind the axis (where it leaves a repelling pole or root
 * from ~1e-16 away, say) until half-way to mu*, then r = mu*. v is kept >= W_MIN
 * (|mu* - mu| about 1e-261; at a pole nu ~ 1e-130 as in first_approximation.c): from that
 * tau_cap on, mu-bar stays and sigma-bar grows at G(mu*).
 *
 * Accuracy. mu0 - r for the poles from 2 sin^2(rho0/2) and 2 cos^2(rho0/2) (no
 * cancellation near a pole); 1 -+ mu from e^w where mu* is that pole, else from 1 -+ mu0
 * and delta = -dir e^w0 expm1(w - w0), so that nu keeps its relative accuracy however close
 * to a pole the axis starts or ends. The roots of b: Aberth's iteration, polished by
 * Newton's method on b; b's leading coefficients below 1e-13 of its largest are dropped
 * (a root beyond ~1e13, whose terms are below the rounding). Near-coincident roots make
 * R_i large and the sums cancel: the error grows like the inverse square of the distance
 * of the roots (regime 5 at the limit, see compensation.h).
 */
#include <math.h>
#include <string.h>

#include "compensation.h"
#include "harmonic_terms.h"

#define W_MIN (-600.0)
#define Z_MAX 300.0
#define N_COEF 6
#define ROOT_MAX_ITER 500
#define NEWTON_MAX_ITER 100
#define TINY (4.0 * 2.220446049250313e-16)
#define NOISE_TOL 1e-13 /* relative to d: the rounding floor of tau(d) is ~1e-15 */
#define ACCEPT_STEP 1e-6 /* the largest Newton step (relative) after which the next iterate is taken */
#define TABLE_TAIL 36.0 /* phase 1: e^-36 ~ 2e-16 of the distance to the nearest other root */

typedef struct {
    double re, im;
} Cx;

static Cx cx(double re, double im) {
    Cx z = {re, im};
    return z;
}
static Cx cx_sub(Cx a, Cx b) { return cx(a.re - b.re, a.im - b.im); }
static Cx cx_mul(Cx a, Cx b) { return cx(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re); }
static Cx cx_div(Cx a, Cx b) {
    /* Smith's algorithm: no overflow for large |b| */
    if (fabs(b.re) >= fabs(b.im)) {
        const double r = b.im / b.re, d = b.re + b.im * r;
        return cx((a.re + a.im * r) / d, (a.im - a.re * r) / d);
    }
    const double r = b.re / b.im, d = b.im + b.re * r;
    return cx((a.re * r + a.im) / d, (a.im * r - a.re) / d);
}
static double cx_abs(Cx a) { return hypot(a.re, a.im); }

/* p(x) and p'(x), p of degree d with coefficients c[0..d] (c[k] of x^k). */
static void poly_eval_cx(const double *c, int d, Cx x, Cx *value, Cx *derivative) {
    Cx v = cx(c[d], 0.0), dv = cx(0.0, 0.0);
    for (int k = d - 1; k >= 0; k--) {
        dv = cx_mul(dv, x);
        dv.re += v.re;
        dv.im += v.im;
        v = cx_mul(v, x);
        v.re += c[k];
    }
    *value = v;
    *derivative = dv;
}

static double poly_eval(const double *c, int d, double x) {
    double v = d >= 0 ? c[d] : 0.0;
    for (int k = d - 1; k >= 0; k--) v = v * x + c[k];
    return v;
}

/* The d roots of c[0] + ... + c[d] x^d (c[d] != 0), Aberth's iteration, Newton-polished. */
static void poly_roots(const double *c, int d, Cx *roots) {
    double bound = 0.0;
    for (int k = 0; k < d; k++) bound = fmax(bound, fabs(c[k] / c[d]));
    const double radius = fmin(1.0 + bound, 1e15);
    for (int k = 0; k < d; k++) {
        const double angle = 6.283185307179586 * (k + 0.25) / d + 0.4;
        roots[k] = cx(radius * cos(angle), radius * sin(angle));
    }
    for (int it = 0; it < ROOT_MAX_ITER; it++) {
        double change = 0.0;
        for (int k = 0; k < d; k++) {
            Cx v, dv;
            poly_eval_cx(c, d, roots[k], &v, &dv);
            if (v.re == 0.0 && v.im == 0.0) continue;
            const Cx ratio = cx_div(v, dv); /* p/p' */
            Cx sum = cx(0.0, 0.0);
            for (int j = 0; j < d; j++) {
                if (j == k) continue;
                const Cx inv = cx_div(cx(1.0, 0.0), cx_sub(roots[k], roots[j]));
                sum = cx(sum.re + inv.re, sum.im + inv.im);
            }
            /* w = ratio / (1 - ratio * sum) */
            const Cx den = cx_sub(cx(1.0, 0.0), cx_mul(ratio, sum));
            const Cx step = cx_div(ratio, den);
            if (!isfinite(step.re) || !isfinite(step.im)) continue;
            roots[k] = cx_sub(roots[k], step);
            change = fmax(change, cx_abs(step) / fmax(1.0, cx_abs(roots[k])));
        }
        if (change <= 1e-15) break;
    }
    for (int k = 0; k < d; k++) {
        for (int it = 0; it < 3; it++) {
            Cx v, dv;
            poly_eval_cx(c, d, roots[k], &v, &dv);
            if (dv.re == 0.0 && dv.im == 0.0) break;
            const Cx step = cx_div(v, dv);
            if (!isfinite(step.re) || !isfinite(step.im)) break;
            roots[k] = cx_sub(roots[k], step);
        }
    }
}

int drift_estimate_has_harmonics(const DriftEstimate *p) {
    for (int j = 0; j < 4; j++)
        if (p->m1h[j] != 0.0 || p->m2h[j] != 0.0) return 1;
    return 0;
}

void drift_estimate_harmonics(const DriftEstimate *p, double m1[6], double m2[6]) {
    m1[0] = p->m11;
    m1[1] = p->m12;
    m2[0] = p->m21;
    m2[1] = p->m22;
    for (int j = 0; j < 4; j++) {
        m1[j + 2] = p->m1h[j];
        m2[j + 2] = p->m2h[j];
    }
}

/* ---- tau(v), sigma(v) in a phase -------------------------------------------------- */

/* delta = mu - mu0 at d = v - v0 in phase k. */
static double delta_of_d(const HarmonicFirst *h, int k, double d) {
    return h->anchor_sign[k] * exp(h->v0[k]) * expm1(d);
}

/* tau, dtau/dd and sigma-bar at d = v - v0 in phase k (d, not v, is the unknown: its
 * relative precision is that of tau, also where v0 is large, e.g. -70 near a pole). */
static void tau_of_d(const HarmonicFirst *h, int k, double d, double *tau, double *dtau, double *sigma,
                     double *mu) {
    const int a = h->anchor[k];
    const double delta = delta_of_d(h, k, d);
    const double dmu_dv = h->anchor_sign[k] * exp(h->v0[k] + d);
    double t = h->res_re[a] * d, dt = h->res_re[a];
    double s = h->sres_re[a] * d;
    for (int i = 0; i < h->n_roots; i++) {
        if (i == a) continue;
        /* x = delta/(mu0 - r), ln(1 + x), and d ln(mu - r)/dv = dmu_dv/((mu0 - r)(1 + x)) */
        const double xr = delta * h->inv_re[i], xi = delta * h->inv_im[i];
        if (xi == 0.0) {
            const double lr = log1p(xr);
            t += h->res_re[i] * lr;
            dt += h->res_re[i] * dmu_dv * h->inv_re[i] / (1.0 + xr);
            s += h->sres_re[i] * lr;
        } else {
            const double lr = 0.5 * log1p(xr * (2.0 + xr) + xi * xi);
            const double li = atan2(xi, 1.0 + xr);
            t += h->res_re[i] * lr - h->res_im[i] * li;
            s += h->sres_re[i] * lr - h->sres_im[i] * li;
            /* dmu_dv inv / (1 + x) */
            const double den = (1.0 + xr) * (1.0 + xr) + xi * xi;
            const double qr = dmu_dv * (h->inv_re[i] * (1.0 + xr) + h->inv_im[i] * xi) / den;
            const double qi = dmu_dv * (h->inv_im[i] * (1.0 + xr) - h->inv_re[i] * xi) / den;
            dt += h->res_re[i] * qr - h->res_im[i] * qi;
        }
    }
    *tau = t;
    *dtau = dt;
    double poly = 0.0;
    for (int j = h->n_poly - 1; j >= 0; j--) poly = poly * delta + h->poly[j];
    *sigma = h->sigma0 + s + poly * delta;
    *mu = h->anchor_root[k] + dmu_dv;
}

/* d in [lo, hi] with tau(d) = tau in phase k (tau(d) monotone there), from guess; sigma-bar
 * there. Newton's method, bisecting where a step leaves the bracket. It stops when the step
 * is at the rounding level (sigma-bar is then the one of the last d evaluated, within the
 * last step, ~1e-15 relative, of the root), or when the last two Newton steps show that the
 * next iterate is within the rounding level of the root (quadratic convergence: its error
 * is about step^3/step_old^2): that iterate is returned without evaluating tau there, and
 * sigma-bar moved to it along its slope dsigma/dd = G(mu) dtau/dd (the error of that, about
 * step^2, is below the rounding too). */
static double solve_d(const HarmonicFirst *h, int k, double tau, double lo, double hi, double guess,
                      double *sigma) {
    const int increasing = k == 0; /* phase 0 moves away from its root, phase 1 towards it */
    double v = guess > lo && guess < hi ? guess : 0.5 * (lo + hi), step_old = HUGE_VAL;
    int newton_old = 0;
    for (int it = 0; it < NEWTON_MAX_ITER; it++) {
        double t, dt, mu;
        tau_of_d(h, k, v, &t, &dt, sigma, &mu);
        const double res = t - tau;
        if (res == 0.0) break;
        if ((res > 0) == increasing)
            hi = v;
        else
            lo = v;
        double vn = 0.5 * (lo + hi);
        int newton = 0;
        if (dt != 0.0) {
            const double vs = v - res / dt;
            if (isfinite(vs) && vs > lo && vs < hi) {
                vn = vs;
                newton = 1;
            }
        }
        const double step = fabs(vn - v), scale = fabs(vn);
        /* converged, or at the rounding floor of tau(d) (the steps stop shrinking): more
         * iterations would only bisect the noise */
        if (step <= TINY * scale || hi - lo <= TINY * scale ||
            (it >= 2 && step >= 0.5 * step_old && step <= NOISE_TOL * scale))
            break;
        if (newton && newton_old && step <= ACCEPT_STEP * fmax(1.0, scale)) {
            const double ratio = step / step_old;
            if (ratio * ratio * step <= 0.25 * TINY * scale) {
                *sigma += poly_eval(h->g, h->gdeg, mu) * dt * (vn - v);
                return vn;
            }
        }
        v = vn;
        step_old = step;
        newton_old = newton;
    }
    return v;
}

/* The start of solve_d in phase k at tau (phase 1: without phase1_offset): the cubic Hermite
 * interpolant of the inverse d(tau) between the nodes of the table around tau, and beyond
 * the last node of phase 1 the line of slope 1/R there (tau(d) is linear to the rounding). */
static double table_guess(const HarmonicFirst *h, int k, double tau) {
    const HarmonicTable *tb = &h->table[k];
    const int n = tb->n;
    if (n < 2) return tau / h->res_re[h->anchor[k]];
    if (tau >= tb->tau[n - 1]) return tb->d0 + (n - 1) * tb->step + (tau - tb->tau[n - 1]) * tb->slope[n - 1];
    if (tau <= tb->tau[0]) return tb->d0 + (tau - tb->tau[0]) * tb->slope[0];
    int lo = 0, hi = n - 1; /* tau[lo] <= tau < tau[hi] */
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (tb->tau[mid] <= tau)
            lo = mid;
        else
            hi = mid;
    }
    const double width = tb->tau[hi] - tb->tau[lo];
    if (!(width > 0.0)) return tb->d0 + lo * tb->step;
    const double x = (tau - tb->tau[lo]) / width, x2 = x * x, x3 = x2 * x;
    const double d_lo = tb->d0 + lo * tb->step, d_hi = tb->d0 + hi * tb->step;
    return (2.0 * x3 - 3.0 * x2 + 1.0) * d_lo + (x3 - 2.0 * x2 + x) * width * tb->slope[lo] +
           (3.0 * x2 - 2.0 * x3) * d_hi + (x3 - x2) * width * tb->slope[hi];
}

/* The table of phase k: HF_TABLE nodes equally spaced in d from d_start to d_end (in the
 * order of increasing tau), with tau and dd/dtau there. */
static void table_build(HarmonicFirst *h, int k, double d_start, double d_end) {
    HarmonicTable *tb = &h->table[k];
    tb->n = 0;
    if (!(d_end != d_start) || !isfinite(d_end - d_start)) return;
    tb->d0 = d_start;
    tb->step = (d_end - d_start) / (HF_TABLE - 1);
    for (int j = 0; j < HF_TABLE; j++) {
        double dt, sg, mu;
        tau_of_d(h, k, d_start + j * tb->step, &tb->tau[j], &dt, &sg, &mu);
        tb->slope[j] = 1.0 / dt;
        if (!isfinite(tb->tau[j]) || !isfinite(tb->slope[j]) || (j > 0 && !(tb->tau[j] > tb->tau[j - 1]))) return;
    }
    tb->n = HF_TABLE;
}

/* ---- init -------------------------------------------------------------------------- */

static int is_multiple(double fprime, double scale) { return fabs(fprime) <= 1e-12 * scale; }

void harmonic_first_init(HarmonicFirst *h, const DriftEstimate *p) {
    memset(h, 0, sizeof *h);
    double m1[6], m2[6], b[N_COEF], g[N_COEF];
    drift_estimate_harmonics(p, m1, m2);
    const double s = sin(p->latitude);
    ng_harm_periodic_poly(m1, m2, s, cos(p->latitude), h->periodic);
    ng_harm_averaged(m1, m2, s, b, g);
    const double mu0 = cos(p->rho0), sin_rho0 = sin(p->rho0);
    const double nu0 = fabs(sin_rho0);
    const double half = 0.5 * p->rho0;
    /* 1 - mu0, 1 + mu0 without cancellation */
    const double one_m = 2.0 * sin(half) * sin(half), one_p = 2.0 * cos(half) * cos(half);
    h->mu0 = mu0;
    h->nu0 = nu0;
    h->one_m0 = one_m;
    h->one_p0 = one_p;
    h->sigma0 = sin_rho0 < 0 ? p->sigma0 + 3.14159265358979323846 : p->sigma0;
    const int on_pole = nu0 == 0.0 || fabs(mu0 / nu0) > sinh(Z_MAX);
    /* b's degree, leading coefficients at the rounding level dropped */
    double bmax = 0.0;
    for (int k = 0; k < N_COEF; k++) bmax = fmax(bmax, fabs(b[k]));
    int deg = N_COEF - 1;
    while (deg >= 0 && !(fabs(b[deg]) > 1e-13 * bmax)) deg--;
    int gdeg = N_COEF - 1;
    while (gdeg >= 0 && g[gdeg] == 0.0) gdeg--;
    for (int k = 0; k < N_COEF; k++) h->g[k] = g[k];
    h->gdeg = gdeg;
    const double b_plus = poly_eval(b, deg, 1.0), b_minus = poly_eval(b, deg, -1.0);
    const double mu_start = on_pole ? (mu0 > 0 ? 1.0 : -1.0) : mu0;
    const double b0 = poly_eval(b, deg, mu_start);
    /* direction: an axis on a pole moves as from just off it */
    const double dir = b0 > 0 ? 1.0 : (b0 < 0 ? -1.0 : 0.0);
    Cx roots[N_COEF];
    if (deg >= 1) poly_roots(b, deg, roots);
    double bprime[N_COEF];
    for (int k = 0; k < deg; k++) bprime[k] = (k + 1) * b[k + 1];
    const double scale = bmax > 0.0 ? bmax : 1.0;
    /* mu* ahead (nearest real root of F in the direction of motion) and the root behind */
    double target = dir > 0 ? 1.0 : -1.0, behind = dir > 0 ? -1.0 : 1.0;
    int target_root = -1, behind_root = -1; /* indices among the roots of b; -1: a pole */
    for (int k = 0; k < deg; k++) {
        if (fabs(roots[k].im) > 1e-10 * fmax(1.0, fabs(roots[k].re))) continue;
        const double r = roots[k].re;
        if (!(r > -1.0 && r < 1.0) || dir == 0.0) continue;
        if ((r - mu_start) * dir > 0 && (r - target) * dir < 0) {
            target = r;
            target_root = k;
        }
        if ((r - mu_start) * dir < 0 && (r - behind) * dir > 0) {
            behind = r;
            behind_root = k;
        }
    }
    h->moving = !on_pole && dir != 0.0;
    /* regime and mu* */
    if (b_plus == 0.0 || b_minus == 0.0) {
        h->regime = 0;
        h->mu_star = dir != 0.0 ? target : mu_start;
    } else if (dir == 0.0) { /* the axis starts on an equilibrium */
        const double fp = (1.0 - mu0 * mu0) * poly_eval(bprime, deg - 1, mu0);
        h->regime = is_multiple(fp, scale) ? 5 : (fp < 0 ? 3 : 4);
        h->mu_star = mu_start;
    } else if (target_root < 0) {
        h->regime = behind_root < 0 ? (target > 0 ? 1 : 2) : 4;
        h->mu_star = behind_root < 0 ? (on_pole ? mu_start : target) : behind;
    } else {
        const double fp = (1.0 - target * target) * poly_eval(bprime, deg - 1, target);
        h->regime = is_multiple(fp, scale) ? 5 : 3;
        h->mu_star = target;
    }
    if (h->moving && h->regime == 5) h->moving = 0; /* a multiple root: no partial fractions */
    if (!h->moving) {
        h->g_rate = poly_eval(g, gdeg, mu_start);
        return;
    }
    h->dir = dir;
    h->g_rate = poly_eval(g, gdeg, target);
    /* every root of F: residues 1/F'(r) and G(r)/F'(r), F'(+-1) = -+2 b(+-1),
     * F'(r) = (1 - r^2) b'(r) at the roots of b */
    int n = 0;
    h->anchor[0] = h->anchor[1] = -1;
    for (int pole = -1; pole <= 1; pole += 2) {
        const double fp = pole > 0 ? -2.0 * b_plus : 2.0 * b_minus;
        h->dist_re[n] = pole > 0 ? -one_m : one_p; /* mu0 - pole */
        h->dist_im[n] = 0.0;
        h->res_re[n] = 1.0 / fp;
        h->res_im[n] = 0.0;
        h->sres_re[n] = poly_eval(g, gdeg, (double)pole) / fp;
        h->sres_im[n] = 0.0;
        if (target_root < 0 && pole == target) h->anchor[1] = n;
        if (behind_root < 0 && pole == behind && !is_multiple(fp, scale)) h->anchor[0] = n;
        n++;
    }
    for (int k = 0; k < deg; k++) {
        const int real = fabs(roots[k].im) <= 1e-10 * fmax(1.0, fabs(roots[k].re));
        /* a conjugate pair: its two terms are conjugate, 2 Re of the one with Im r > 0 */
        if (!real && roots[k].im < 0) continue;
        const double weight = real ? 1.0 : 2.0;
        const Cx r = real ? cx(roots[k].re, 0.0) : roots[k];
        Cx bv, bd;
        poly_eval_cx(b, deg, r, &bv, &bd);
        const Cx fp = cx_mul(cx_sub(cx(1.0, 0.0), cx_mul(r, r)), bd);
        const Cx res = cx_div(cx(weight, 0.0), fp);
        Cx gv = cx(0.0, 0.0), gd;
        if (gdeg >= 0) poly_eval_cx(g, gdeg, r, &gv, &gd);
        const Cx sres = cx_mul(gv, res);
        h->dist_re[n] = mu0 - r.re;
        h->dist_im[n] = -r.im;
        h->res_re[n] = res.re;
        h->res_im[n] = res.im;
        h->sres_re[n] = sres.re;
        h->sres_im[n] = sres.im;
        if (k == target_root) h->anchor[1] = n;
        if (k == behind_root && !is_multiple(fp.re, scale)) h->anchor[0] = n;
        n++;
    }
    h->n_roots = n;
    for (int i = 0; i < n; i++) {
        const Cx inv = cx_div(cx(1.0, 0.0), cx(h->dist_re[i], h->dist_im[i]));
        h->inv_re[i] = inv.re;
        h->inv_im[i] = inv.im;
    }
    /* polynomial part P of G/F, F = (1 - mu^2) b = sum f[k] mu^k, and int_mu0^mu P */
    double f[N_COEF + 2] = {0};
    for (int k = 0; k <= deg; k++) {
        f[k] += b[k];
        f[k + 2] -= b[k];
    }
    const int fdeg = deg + 2;
    double rem[N_COEF], quot[N_COEF] = {0};
    for (int k = 0; k < N_COEF; k++) rem[k] = g[k];
    for (int k = gdeg - fdeg; k >= 0; k--) {
        quot[k] = rem[k + fdeg] / f[fdeg];
        for (int j = 0; j <= fdeg; j++) rem[k + j] -= quot[k] * f[j];
    }
    const int qdeg = gdeg - fdeg;
    h->n_poly = qdeg >= 0 ? qdeg + 1 : 0;
    /* int_mu0^{mu0 + delta} P = sum_d poly[d] delta^(d+1), poly[d] = P^(d)(mu0)/(d+1)! */
    for (int d = 0; d < h->n_poly; d++) {
        double taylor = 0.0; /* P^(d)(mu0)/d!, qdeg <= 3 */
        for (int k = d; k <= qdeg; k++) {
            double binom = 1.0;
            for (int i = 0; i < d; i++) binom = binom * (k - i) / (i + 1);
            taylor += quot[k] * binom * pow(mu0, k - d);
        }
        h->poly[d] = taylor / (d + 1);
    }
    /* the two phases: mu = anchor + sign e^v, from the root behind to the midpoint, then
     * from the midpoint to mu*; distances to the poles from 1 -+ mu0 */
    const double d_target = target == 1.0 ? one_m : (target == -1.0 ? one_p : fabs(target - mu0));
    const double d_behind = behind == 1.0 ? one_m : (behind == -1.0 ? one_p : fabs(mu0 - behind));
    const double half_way = 0.5 * (d_target + d_behind);
    h->anchor_root[0] = behind;
    h->anchor_root[1] = target;
    h->anchor_sign[0] = dir;
    h->anchor_sign[1] = -dir;
    h->v0[0] = log(d_behind);
    h->v0[1] = log(d_target);
    double dt, sg, mu;
    if (h->anchor[0] >= 0 && d_behind < half_way) {
        h->v_end[0] = log(half_way);
        h->v_end[1] = log(half_way);
        tau_of_d(h, 0, h->v_end[0] - h->v0[0], &h->tau_mid, &dt, &sg, &mu);
    } else {
        h->anchor[0] = -1;
        h->v_end[1] = h->v0[1];
        h->tau_mid = 0.0;
    }
    /* tau at the start of phase 1 from phase 1's own sums: tau_mid + (its offset) */
    double t_start;
    tau_of_d(h, 1, h->v_end[1] - h->v0[1], &t_start, &dt, &sg, &mu);
    h->phase1_offset = h->tau_mid - t_start;
    tau_of_d(h, 1, W_MIN - h->v0[1], &h->tau_cap, &dt, &h->sigma_cap, &mu);
    h->tau_cap += h->phase1_offset;
    /* the starting points of solve_d; phase 1 down to where the other roots' terms are
     * constant to the rounding */
    if (h->anchor[0] >= 0) table_build(h, 0, 0.0, h->v_end[0] - h->v0[0]);
    double nearest = HUGE_VAL;
    for (int i = 0; i < h->n_roots; i++)
        if (i != h->anchor[1])
            nearest = fmin(nearest, cx_abs(cx(h->dist_re[i] - h->dist_re[h->anchor[1]],
                                              h->dist_im[i] - h->dist_im[h->anchor[1]])));
    const double d_tail = fmax(W_MIN, log(nearest) - TABLE_TAIL) - h->v0[1];
    table_build(h, 1, h->v_end[1] - h->v0[1], fmin(d_tail, h->v_end[1] - h->v0[1]));
}

void harmonic_first_eval(const HarmonicFirst *h, double tau, double *mu, double *nu, double *sigma) {
    if (!(tau > 0.0) || !h->moving) {
        *mu = h->mu0;
        *nu = h->nu0;
        *sigma = h->sigma0 + h->g_rate * (tau > 0.0 ? tau : 0.0);
        return;
    }
    double d, sg, s_extra = 0.0;
    int k;
    if (tau < h->tau_mid) {
        k = 0;
        d = solve_d(h, 0, tau, 0.0, h->v_end[0] - h->v0[0], table_guess(h, 0, tau), &sg);
    } else if (tau < h->tau_cap) {
        k = 1;
        const double t1 = tau - h->phase1_offset;
        d = solve_d(h, 1, t1, W_MIN - h->v0[1], h->v_end[1] - h->v0[1], table_guess(h, 1, t1), &sg);
    } else {
        double t, dt, mu_cap;
        k = 1;
        d = W_MIN - h->v0[1];
        tau_of_d(h, k, d, &t, &dt, &sg, &mu_cap);
        s_extra = h->g_rate * (tau - h->tau_cap);
    }
    const double delta = delta_of_d(h, k, d), ev = exp(h->v0[k] + d);
    const double anchor = h->anchor_root[k];
    /* 1 - mu, 1 + mu */
    const double one_m = anchor == 1.0 ? ev : h->one_m0 - delta;
    const double one_p = anchor == -1.0 ? ev : h->one_p0 + delta;
    *mu = anchor + h->anchor_sign[k] * ev;
    *nu = sqrt(fmax(0.0, one_m * one_p));
    *sigma = sg + s_extra;
}

void harmonic_periodic_terms(const HarmonicFirst *h, double mu, double nu, double sigma, double tau, double *u,
                             double *v_nu2) {
    /* a_h, b_h of both rows: the polynomials of ng_harm_periodic_poly on shared powers of mu */
    enum { NH = NG_HARM_PERIODIC_H, ND = NG_HARM_PERIODIC_DEGREE + 1 };
    double power[ND];
    power[0] = 1.0;
    for (int d = 1; d < ND; d++) power[d] = power[d - 1] * mu;
    double coef[2][2][NH];
    for (int r = 0; r < 2; r++)
        for (int q = 0; q < 2; q++)
            for (int k = 0; k < NH; k++) {
                const double *c = h->periodic[r][q][k];
                double sum = 0.0;
                for (int d = ND - 1; d >= 0; d--) sum += c[d] * power[d];
                coef[r][q][k] = k % 2 == 0 ? nu * sum : sum; /* odd h = k + 1 carry nu */
            }
    /* int_0^tau cos(h theta') = (sin h theta + sin h sigma)/h,
     * int_0^tau sin(h theta') = (cos h sigma - cos h theta)/h, theta = tau - sigma */
    const double theta = tau - sigma;
    const double ct = cos(theta), st = sin(theta), cs = cos(sigma), ss = sin(sigma);
    double cth = 1.0, sth = 0.0, csh = 1.0, ssh = 0.0;
    double su = 0.0, sv = 0.0;
    for (int k = 0; k < NH; k++) {
        const double cth1 = cth * ct - sth * st, sth1 = sth * ct + cth * st;
        const double csh1 = csh * cs - ssh * ss, ssh1 = ssh * cs + csh * ss;
        cth = cth1;
        sth = sth1;
        csh = csh1;
        ssh = ssh1;
        const double ic = (sth + ssh) / (k + 1), is = (csh - cth) / (k + 1);
        su += coef[0][0][k] * ic + coef[0][1][k] * is;
        sv += coef[1][0][k] * ic + coef[1][1][k] * is;
    }
    *u = su;
    *v_nu2 = sv;
}
