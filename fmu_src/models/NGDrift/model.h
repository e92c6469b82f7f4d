/* NGDrift: the gyro's full drift model. The state the FMI layer saves and restores. */
#ifndef NGDRIFT_MODEL_H
#define NGDRIFT_MODEL_H

#include "drift_propagator.h"

typedef struct {
    DriftPropagator propagator;
    double earth_rate; /* rad/s */
    double start_time; /* s */
    AxisSample sample; /* at the current communication point */
    int geometry_stale; /* rho, sigma, drift_angle not yet computed from sample */
    double sigma_reference; /* Model Exchange: sigma at the last completed integrator step */
} ModelState;

#endif
