/* NGCompensator: the onboard drift compensator. The state the FMI layer saves and restores. */
#ifndef NGCOMPENSATOR_MODEL_H
#define NGCOMPENSATOR_MODEL_H

#include "compensation.h"
#include "drift_propagator.h"

typedef struct {
    int method;                   /* CompensationMethod */
    double earth_rate;            /* rad/s */
    double start_time;            /* s */
    FirstApproximation first;     /* methods 1 and 2; regime and mu_star for all */
    SecondApproximation second;   /* method 3 */
    DriftPropagator numerical;    /* method 4 */
    double sigma_hat;             /* last predicted azimuth (method 0 and continuity) */
    int pole_reported;            /* the singular-at-the-pole note of method 2 was logged */
    int derived_stale;            /* rho_hat and residual not yet computed for the current values */
    int sigma_stale;              /* method 3: sigma_hat not yet computed for the current prediction */
    /* base = moving (moving-base.md) */
    int moving;
    double g_ref, force_exponent; /* m/s^2, 1 */
    double longitude0;            /* nav_longitude at the start time, rad */
    double tau_now;               /* tau of the current communication point */
    int have_previous;            /* the inputs of an earlier communication point are known */
    double tau_previous, latitude_previous, longitude_previous;
    MovingCompensator moving_methods; /* methods 1, 2, 3 */
    /* fmi2SetRealInputDerivatives: d/dt (per s) and d2/dt2 (per s^2) of f_x, f_y, f_z,
     * nav_latitude, nav_longitude at tau_now, for the next step only (0: the inputs hold) */
    double input_rate[2][5];
    int position_rate_given; /* bit 0: d(nav_latitude)/dt set, bit 1: d(nav_longitude)/dt set */
} ModelState;

#endif
