/*
 * The compensator's analytic predictions of the drifted axis (model.md sections 3-4,
 * second-order.md). Plain data and plain functions: every struct is pointer-free so
 * that the FMI layer can copy it as FMU state.
 */
#ifndef COMPENSATION_H
#define COMPENSATION_H

#include "dop853.h"
#include "drift_field.h"
#include "harmonic_terms.h"
#include "second_order_terms.h"

typedef struct {
    double m11, m12, m21, m22; /* estimated drift coefficients (dimensionless) */
    double latitude;           /* rad */
    double rho0, sigma0;       /* initial axis, rad */
    double m1h[4], m2h[4];     /* m13 ... m16 and m23 ... m26 (harmonics.md), 0 by default */
} DriftEstimate;

/* 1 if a harmonic above the second is non-zero. */
int drift_estimate_has_harmonics(const DriftEstimate *p);
/* m1 = m11 ... m16, m2 = m21 ... m26. */
void drift_estimate_harmonics(const DriftEstimate *p, double m1[6], double m2[6]);

/* ---- method 1 with the higher harmonics (harmonic_first.c) --------------------
 * mu-bar' = F(mu) = (1 - mu^2) b(mu), sigma-bar' = G(mu) (harmonics.md; b, G from
 * harmonic_terms.c), closed form by partial fractions over the roots of F, inverted by a
 * safeguarded Newton in w = ln|mu* - mu-bar| (mu* the equilibrium mu-bar tends to). */

#define HF_MAX_ROOTS 7 /* the poles +-1 and the up to five roots of b */
#define HF_TABLE 48    /* nodes of the table of a phase */

/* Starting points of the inversion in a phase: d = d0 + j step, the nodes in the order of
 * increasing tau, with tau(d) and dd/dtau there (n = 0: not used). */
typedef struct {
    int n;
    double d0, step;
    double tau[HF_TABLE], slope[HF_TABLE];
} HarmonicTable;

typedef struct {
    int regime;       /* see harmonic_first_init */
    double mu_star;   /* see harmonic_first_init */
    int moving;       /* 0: mu-bar stays at mu0 (an equilibrium, or b = 0) */
    double mu0, nu0, sigma0;
    double one_m0, one_p0; /* 1 - mu0, 1 + mu0 (from rho0, without cancellation) */
    double g_rate;    /* sigma-bar' while mu-bar stays: G(mu0), or G(mu*) after tau_cap */
    double dir;       /* sign of mu-bar' */
    int n_roots;      /* the roots r_i of F, a complex pair as one (residues doubled: 2 Re) */
    double dist_re[HF_MAX_ROOTS], dist_im[HF_MAX_ROOTS]; /* mu0 - r_i */
    double inv_re[HF_MAX_ROOTS], inv_im[HF_MAX_ROOTS];   /* 1/(mu0 - r_i) */
    double res_re[HF_MAX_ROOTS], res_im[HF_MAX_ROOTS];   /* residue of 1/F at r_i */
    double sres_re[HF_MAX_ROOTS], sres_im[HF_MAX_ROOTS]; /* residue of G/F at r_i */
    double anchor_root[2]; /* phase 0: the equilibrium behind mu0; phase 1: mu* */
    int anchor[2];         /* their indices among the roots (-1: phase 0 not used) */
    double anchor_sign[2]; /* mu = anchor_root + anchor_sign e^v */
    double v0[2];          /* ln|mu0 - anchor_root| */
    double v_end[2];       /* phase 0 ends, phase 1 starts at v_end (the midpoint) */
    double tau_mid;        /* phase 0 for tau < tau_mid */
    double phase1_offset;  /* tau = tau_of_v(phase 1) + phase1_offset */
    int n_poly;       /* sigma-bar: + sum_d poly[d] (mu - mu0)^(d+1), the polynomial part */
    double poly[6];
    double tau_cap, sigma_cap; /* beyond tau_cap mu-bar is at mu* to machine precision */
    double g[6];      /* G(mu) = sum_d g[d] mu^d, degree gdeg */
    int gdeg;
    HarmonicTable table[2]; /* phase 1's from its start down to where tau(d) is linear */
    /* method 2's periodic terms: the mu-polynomials of ng_harm_periodic_poly at the estimate */
    double periodic[2][2][NG_HARM_PERIODIC_H][NG_HARM_PERIODIC_DEGREE + 1];
} HarmonicFirst;

/* Regime (harmonics.md; for two harmonics the codes of first_approximation_regime):
 * 1 to the north pole, 2 to the south pole, with no equilibrium in (-1, 1) behind the
 * axis; 3 to a stable equilibrium mu* in (-1, 1) (also: the axis starts on it);
 * 4 to a pole, away from the equilibrium mu* in (-1, 1) behind it (also: the axis starts on
 * an unstable one); 5 to (or on) a multiple root mu* of F in (-1, 1) (semi-stable);
 * 0 a multiple root of F at a pole (b(1) = 0 or b(-1) = 0). An axis on a pole moves as from
 * just off it. mu_star: the equilibrium of the regime (1, 2: the pole, or mu0 on a pole).
 * Exactly on a multiple root the closed form is not used: mu-bar stays (regime 5), and
 * where the axis tends to one from the side it approaches algebraically, slowly; there
 * the partial fractions lose accuracy like the inverse distance of the nearby roots. */
void harmonic_first_init(HarmonicFirst *h, const DriftEstimate *p);
/* Method 2's periodic terms with the harmonics, the construction of (3.4): u and nu^2 v at
 * (mu-bar, nu-bar, sigma-bar) and tau (v = the second / nu-bar^2). */
void harmonic_periodic_terms(const HarmonicFirst *h, double mu, double nu, double sigma, double tau, double *u,
                             double *v_nu2);
/* mu-bar, nu-bar, sigma-bar at tau >= 0 (tau <= 0: the initial values). */
void harmonic_first_eval(const HarmonicFirst *h, double tau, double *mu, double *nu, double *sigma);

/* ---- method 1: first approximation (3.1), closed form ----------------------- */

typedef struct {
    DriftEstimate p;
    double f1mu, f2mu, f1sigma, f2sigma; /* coefficients of (3.1), per unit tau */
    double z0;                           /* atanh(cos rho0); +-inf at a pole */
    int on_pole;                         /* rho0 is 0 or pi: the axis stays there */
    int harmonics;                       /* a harmonic above the second: h is used */
    HarmonicFirst h;
} FirstApproximation;

void first_approximation_init(FirstApproximation *fa, const DriftEstimate *p);
/* mu-bar, nu-bar = sqrt(1 - mu-bar^2) and sigma-bar (rad, continuous) at tau >= 0 */
void first_approximation_eval(const FirstApproximation *fa, double tau, double *mu, double *nu,
                              double *sigma);
/* 1 north pole, 2 south pole, 3 to mu*, 4 away from mu*, 0 boundary |f1mu| = |f2mu| */
int first_approximation_regime(const FirstApproximation *fa);
/* mu* in regimes 3 and 4; otherwise the limit of mu-bar (+-1, or mu0 if it never moves) */
double first_approximation_mu_star(const FirstApproximation *fa);

/* Method 1: the axis (unit vector) and its continuous azimuth at tau >= 0. */
void first_approximation_axis(const FirstApproximation *fa, double tau, double k[3], double *sigma);
/* Method 2: (3.1)+(3.2)+(3.4) as printed. Returns 1 where the printed 1/nu-bar terms are
 * singular (the axis at a pole) and a regular limit was used instead, else 0. */
int improved_first_approximation_axis(const FirstApproximation *fa, double tau, double k[3],
                                      double *sigma);

/* Method 2's axis, the printed (3.2)+(3.4) of the two-harmonic torque m = {m11, m12, m21, m22}
 * at latitude (rad), from mu-bar, nu-bar, sigma-bar and the phase tau of the vertical
 * (on_pole: the regular limit at the pole). Returns 1 where that limit was used, else 0. */
int improved_periodic_axis(const double m[4], double latitude, double mb, double nb, double sb, double tau,
                           int on_pole, double k[3], double *sigma);

/* ---- method 3: second-order averaging, pole-regular vector form --------------- */

/* With the higher harmonics (harmonic_second.c): Omega, W and U~ = U~1 + U~2 from the
 * averaging construction carried out at init on the polynomials of the sympy-generated
 * torque (exact), stored as polynomials on the sphere. */
#define HS_DEGREE 13    /* degree of U~ in the axis (2 N + 1) */
#define HS_RATE_COEF 14 /* coefficients of Omega, W in K3 (degrees <= 12, <= 11) */
#define HS_W_COEF 196   /* sum over a = -13 ... 13 of 14 - |a| */
#define HS_Z_COEF 105   /* sum over a = 0 ... 13 of 14 - a */

typedef struct {
    double omega_poly[HS_RATE_COEF], w_poly[HS_RATE_COEF]; /* coefficients of K3^d */
    /* U~_x + i U~_y = sum_a w^a P_a(Z) (w^a read as wb^|a| for a < 0), U~_z likewise with
     * real values (a >= 0 stored); P_a as Z-polynomial coefficients, a = -13 ... 13 in turn */
    double pw_re[HS_W_COEF], pw_im[HS_W_COEF], pz_re[HS_Z_COEF], pz_im[HS_Z_COEF];
} HarmonicSecond;

void harmonic_second_init(HarmonicSecond *hs, const DriftEstimate *p);
/* Omega(K3) and W(K3) of the averaged equation, per unit tau. */
void hs_rates(const HarmonicSecond *hs, double mu, double *omega, double *w);
/* U~1 + U~2 at the Earth-frame unit axis Kt. */
void hs_u(const HarmonicSecond *hs, const double Kt[3], double U[3]);

typedef struct {
    DriftEstimate p;
    double coef[6];    /* {m11, m12, m21, m22, sin, cos of the latitude}: p of second_order_terms.h */
    double ucoef[NG_AVG2_U_NCOEF]; /* coefficients of U~1 + U~2 (ng_avg2_u_coefficients) */
    Dop853 averaged;   /* the averaged equation in y = (z, psi): K3 = tanh z, sigma-bar = sigma_bar0 + psi */
    double K0[3];      /* averaged initial axis, from k0 = K0 + U1(K0, 0) + U2(K0, 0) */
    double sigma_bar0; /* azimuth of K0 (sigma0 where K0 is on a pole) */
    double pole;       /* +-1 where K0 is exactly on a pole (it stays there; averaged unused), else 0 */
    double tau_last;   /* tau of the last prediction (0 after init) */
    AzimuthAnchor anchor; /* the azimuth of the last prediction, for continuity */
    int harmonics;     /* a harmonic above the second: hs replaces coef and ucoef */
    HarmonicSecond hs;
} SecondApproximation;

/* Returns DOP853_OK, or the integrator's error for the averaged equation. */
Dop853Status second_approximation_init(SecondApproximation *sa, const DriftEstimate *p, double tolerance);
/* The axis at tau, tau not before the previous call's tau, and with sigma != NULL its
 * continuous azimuth (the turns are counted at every call; the azimuth itself costs an
 * atan2, which a caller that reads it rarely leaves to second_approximation_sigma). */
Dop853Status second_approximation_axis(SecondApproximation *sa, double tau, double k[3], double *sigma);
/* The continuous azimuth of the last prediction (sigma0 before the first). */
double second_approximation_sigma(const SecondApproximation *sa);

/* ---- methods 1, 2, 3 on a moving base (moving-base.md; tools/derive_moving.py) ---------
 * The vertical of the vehicle's geodetic position, up = (cos phi cos theta, cos phi sin theta,
 * sin phi) with the phase theta = tau + lambda - lambda0, turns at 1/r = 1 + lambda'/U; the
 * torque scales with s = (|f|/g_ref)^p. With theta as the fast variable, dtau/dtheta = r:
 *   averaged  K' = s A1(m; phi) + r s^2 A2(m; phi)   (first, improved: A1 only)
 *   periodic  u1 = r s U1(m; K, theta, phi),  u2 = (r s)^2 U2(m; K, theta, phi)
 * i.e. the fixed-base construction in theta with the coefficients r s m, the rate divided by r.
 * phi is linear in tau over a communication step in the averaged equation (stepped by DOP853);
 * the periodic terms hold the step's phi, r, s, and at each new step K is re-anchored so that
 * the predicted axis at that instant is continuous (solved exactly): that is the correction
 * -(1 + du/dK)^-1 [(du/dphi) phi' + (du/dr) r' + (du/ds) s'] of the slowly varying parameters,
 * summed step by step, periodic at order m and with a secular part of order m^2 phi', m^2 r'. */

typedef struct {
    double tau;           /* the communication point the parameters hold from */
    double latitude;      /* phi there, rad */
    double latitude_rate; /* dphi/dtau over the step */
    double phase;         /* theta at tau */
    double phase_rate;    /* dtheta/dtau = 1/r = 1 + lambda'/U over the step */
    double scale;         /* s = (|f|/g_ref)^p over the step */
} MovingVertical;

typedef struct {
    int method;                    /* 1 first, 2 improved, 3 second */
    double m[4];                   /* m11, m12, m21, m22 */
    MovingVertical v;              /* the parameters of the current step */
    double K[3];                   /* averaged axis at tau_K (unit) */
    double tau_K;
    double sigma_bar;              /* continuous azimuth of K */
    double ucoef[NG_AVG2_U_NCOEF]; /* second: U~1 + U~2 for r s m at the step's phi */
    double tolerance;
    double tau_last;               /* tau of the last prediction */
    double sigma_last;             /* its azimuth, for continuity */
} MovingCompensator;

/* The specific force the navigation system's position implies (moving-base.md, height 0,
 * no sea motion): a vehicle at geodetic latitude phi moving over ground at v_north, v_east
 * (m/s) on a loxodrome, f = r'' + 2 Omega x r' + gamma(phi) up, in its local frame:
 * tilt_north, tilt_east (rad, the direction of f from the ellipsoid normal) and |f| (m/s^2). */
void navigation_specific_force(double latitude, double v_north, double v_east, double earth_rate,
                               double *tilt_north, double *tilt_east, double *magnitude);
/* WGS-84 radii of curvature N (prime vertical) and M (meridian) at latitude phi, m. */
void wgs84_radii(double latitude, double *n, double *m);

/* The averaged axis from the initial axis (rho0, sigma0 of p; the latitude and m13 ... m26 of p
 * are not used) with the vertical v0 at tau = v0->tau. DOP853_BAD_ARGUMENT for a method other
 * than 1, 2, 3 or a non-finite value. */
Dop853Status moving_compensator_init(MovingCompensator *mc, int method, const DriftEstimate *p,
                                     const MovingVertical *v0, double tolerance);
/* A new step from v->tau (>= the last prediction's tau, where K is brought by the averaged
 * equation): re-anchors K (the prediction at v->tau with v equals the one with the old
 * parameters at their extrapolated phase), then holds v. */
Dop853Status moving_compensator_set_vertical(MovingCompensator *mc, const MovingVertical *v);
/* The axis at tau >= v.tau, within the current step. */
Dop853Status moving_compensator_axis(MovingCompensator *mc, double tau, double k[3], double *sigma);

#endif
