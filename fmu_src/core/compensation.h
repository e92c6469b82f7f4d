/*
 * The compensator's analytic predictions of the drifted axis (model.md sections 3-4,
 * second-order.md). Plain data and plain functions: every struct is pointer-free so
 * that the FMI layer can copy it as FMU state.
 */
#ifndef COMPENSATION_H
#define COMPENSATION_H

#include "dop853.h"
#include "second_order_terms.h"

typedef struct {
    double m11, m12, m21, m22; /* estimated drift coefficients (dimensionless) */
    double latitude;           /* rad */
    double rho0, sigma0;       /* initial axis, rad */
} DriftEstimate;

/* ---- method 1: first approximation (3.1), closed form ----------------------- */

typedef struct {
    DriftEstimate p;
    double f1mu, f2mu, f1sigma, f2sigma; /* coefficients of (3.1), per unit tau */
    double z0;                           /* atanh(cos rho0); +-inf at a pole */
    int on_pole;                         /* rho0 is 0 or pi: the axis stays there */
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

/* ---- method 3: second-order averaging, pole-regular vector form --------------- */

typedef struct {
    DriftEstimate p;
    double coef[6];    /* {m11, m12, m21, m22, sin, cos of the latitude}: p of second_order_terms.h */
    double ucoef[NG_AVG2_U_NCOEF]; /* coefficients of U~1 + U~2 (ng_avg2_u_coefficients) */
    Dop853 averaged;   /* the averaged equation in y = (z, psi): K3 = tanh z, sigma-bar = sigma_bar0 + psi */
    double K0[3];      /* averaged initial axis, from k0 = K0 + U1(K0, 0) + U2(K0, 0) */
    double sigma_bar0; /* azimuth of K0 (sigma0 where K0 is on a pole) */
    double pole;       /* +-1 where K0 is exactly on a pole (it stays there; averaged unused), else 0 */
    double tau_last;   /* tau of the last prediction (0 after init) */
    double sigma_last; /* azimuth of the last prediction, for continuity */
} SecondApproximation;

/* Returns DOP853_OK, or the integrator's error for the averaged equation. */
Dop853Status second_approximation_init(SecondApproximation *sa, const DriftEstimate *p, double tolerance);
/* The axis at tau, tau not before the previous call's tau. */
Dop853Status second_approximation_axis(SecondApproximation *sa, double tau, double k[3], double *sigma);

#endif
