/*
 * The fixed-base drift equation integrated by Taylor series, in the frame that turns with
 * the Earth.
 *
 * There K = Rz(-tau) k, the vertical U = (cos lat, 0, sin lat) is constant, and the equation
 * of drift_torque becomes autonomous and polynomial (rotations commute with its cross and
 * dot products):
 *     K' = A(C) (U x K) + B(C) (U |K|^2 - K C) + (K_y, -K_x, 0),   C = U . K.
 * Its Taylor coefficients follow one from another by sums of products (Cauchy products),
 * with no vertical to evaluate: order p costs about (8 + d) p^2 / 2 multiply-adds for
 * A and B of degree d (d = 1 with two harmonics). An order-20 step covers several hours
 * where DOP853 needs a dozen right-hand sides an hour, and the series is its own dense
 * output, so the outputs cost a polynomial evaluation each. The equation keeps |K| fixed,
 * so |K|^2 is the constant of the step's start, and each step starts from a unit K: on the
 * invariant sphere the series are those of the equation itself.
 *
 * Plain data, no pointers: a copy is a valid state (FMU states are memcpy'd).
 */
#ifndef DRIFT_TAYLOR_H
#define DRIFT_TAYLOR_H

#include "drift_field.h"

#define DRIFT_TAYLOR_MAX_ORDER 32

typedef struct {
    double t, t_old;  /* tau now and at the start of the last step */
    double t_stop;    /* no step crosses it */
    double tol;       /* the truncation a step may leave, on the unit axis */
    int order;        /* the degree of the series */
    int has_step;     /* a step has been taken: series is valid on [t_old, t] */
    double K[3];      /* the Earth-frame axis at t (unit) */
    double k[3];      /* the inertial axis at t */
    double series[3][DRIFT_TAYLOR_MAX_ORDER + 1]; /* K(t_old + s) = sum_n series[i][n] s^n */
    long n_steps;
} DriftTaylor;

/* The largest step in tau (2 rad, under eight hours): the coefficients' decay is judged on
 * the last two terms, and a third of a day keeps that judgement within the forcing's period. */
#define DRIFT_TAYLOR_MAX_STEP 2.0

/* The series degree for a tolerance: the cheapest for the drift's forcing (harmonics of the
 * day), about 0.7 ln(1/tol), in [8, DRIFT_TAYLOR_MAX_ORDER]. */
int drift_taylor_order(double tol);

/* Starts at tau0 from the inertial axis k0 (any length; it is normalised). */
void drift_taylor_init(DriftTaylor *s, double tau0, const double k0[3], double tol);
/* One step on field (n_harmonics <= DRIFT_HARMONICS, no specific force), not beyond t_stop
 * (it ends there exactly when it reaches it). 0 on success, -1 when the step size is not a
 * positive finite number (a non-finite coefficient or state). */
int drift_taylor_step(DriftTaylor *s, const DriftField *field);
/* The inertial axis at tau in [t_old, t] of the last step (unnormalised: |k| = 1 to the
 * truncation). */
void drift_taylor_dense(const DriftTaylor *s, double tau, double k[3]);

#endif
