/* NGDrift: the gyro's full drift model. The state the FMI layer saves and restores. */
#ifndef NGDRIFT_MODEL_H
#define NGDRIFT_MODEL_H

#include "drift_propagator.h"

typedef struct {
    DriftPropagator propagator;
    double earth_rate; /* rad/s */
    double start_time; /* s */
} ModelState;

#endif
