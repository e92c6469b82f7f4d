/*
 * Numerical propagation of the full drift model: on a fixed base the Taylor series of the
 * equation in the Earth's frame (drift_taylor.h), on a moving one DOP853 with dense output.
 * Either way the solution at any requested time comes from the same sequence of integrator
 * steps, whatever the caller's time grid.
 */
#ifndef DRIFT_PROPAGATOR_H
#define DRIFT_PROPAGATOR_H

#include <stddef.h>

#include "dop853.h"
#include "drift_field.h"
#include "drift_taylor.h"


typedef struct {
    DriftField field;
    int uses_taylor;    /* a fixed base: the Taylor integrator; a moving one: DOP853 */
    int stepped;        /* a step has been taken (by either) */
    DriftTaylor taylor;
    Dop853 ode;
    double field_since; /* tau from which field holds (0, or the last drift_propagator_set_field) */
    double k0[3];
    AzimuthAnchor step_start, step_end; /* at the start and the end of the last step */
} DriftPropagator;

/* A sample: the axis, and what its geometry needs (drift_sample_geometry computes it only
 * when it is wanted; the sample is plain data and stays valid after later steps). */
typedef struct {
    double k[3];        /* unit axis in the inertial frame */
    double rho, sigma;  /* polar distance, continuous azimuth (by drift_sample_geometry) */
    double drift_angle; /* great-circle angle from the initial axis (by drift_sample_geometry) */
    double k0[3];       /* the initial axis */
    AzimuthAnchor anchor; /* the azimuth of a nearby point (the start of the step) */
    int initial;        /* at the initial point: sigma is sigma0, the drift angle 0 */
} AxisSample;

/* DOP853's hmax (a moving base) bounds the step in tau so the error estimate never spans a
 * day unseen. */
#define DRIFT_MAX_STEP 1.0
/* Work bound of one sample call: with |m| <= 1 and tolerance >= 1e-15 a step is longer
 * than 1e-2 in tau, so this leaves a margin of 100. */
#define DRIFT_STEPS_PER_TAU 1e4
#define DRIFT_MIN_STEP_BUDGET 1e5
/* Absolute work bound of one sample call, whatever tau (under a second at -O2). A span
 * longer than this many steps of DRIFT_MAX_STEP cannot be reached and fails at once. */
#define DRIFT_MAX_STEPS_PER_SAMPLE 1e6

/* tau where the integrator stands (the end of its last step). */
double drift_propagator_time(const DriftPropagator *p);

/* Tolerances the integrator honours: double precision below, drift-worthy accuracy above. */
#define DRIFT_TOLERANCE_FLOOR 1e-15
#define DRIFT_TOLERANCE_CEILING 1e-3

/* The tolerance to integrate with for a requested one: clamped to [floor, ceiling]. When
 * it differs, note (size bytes) says so; otherwise note is the empty string. */
double drift_usable_tolerance(double requested, char *note, size_t size);

Dop853Status drift_propagator_init(DriftPropagator *p, const DriftField *field, double rho0, double sigma0,
                                   double tolerance);
/* The axis at tau >= the last requested tau (out->k and what the geometry needs);
 * tau <= the stop (DOP853_BAD_ARGUMENT otherwise). */
Dop853Status drift_propagator_sample(DriftPropagator *p, double tau, AxisSample *out);

/* Field segments, for a field that changes at given instants (an input that is a new
 * polynomial at each communication point, a random coefficient updated every T):
 * drift_propagator_set_stop(p, tau_b) keeps every integrator step from crossing tau_b;
 * once a sample at tau_b has brought the integrator there, drift_propagator_set_field
 * replaces the field from that instant on (one right-hand-side call; the step size carries
 * over). Later samples must be at tau >= that instant. */
void drift_propagator_set_stop(DriftPropagator *p, double tau_stop);
/* DOP853_BAD_ARGUMENT unless the integrator stands at a stop (or has not stepped). */
Dop853Status drift_propagator_set_field(DriftPropagator *p, const DriftField *field);
/* base = moving (moving-base.md): one field segment of the specific force from what a
 * navigation system gives at the segment's start, the force f (m/s^2, frame xi) and its
 * time derivatives rate[0] = df/dt (m/s^3) and rate[1] = d2f/dt2 (m/s^4) (0: f holds), over
 * [tau0, tau_end], the same instants t0 and t_end in s. */
typedef struct {
    double f[3];
    double rate[2][3];
    double g_ref, exponent;  /* m/s^2 (> 0), force_exponent */
    double earth_rate;       /* rad/s: d/dtau = (d/dt) / earth_rate */
    double tau0, tau_end, t0, t_end;
} DriftForceSegment;

/* Makes the segment p's field, f(tau) = f + f' d + f'' d^2/2 with d = tau - tau0 and the
 * derivatives per tau, and stops the integrator at tau_end (it must stand at tau0: at a
 * stop, or not yet stepped). The force must be non-zero and finite at tau0, the middle
 * and tau_end: otherwise p is left as it was and the result is DOP853_BAD_ARGUMENT with
 * note (size bytes) saying what f is and at which t (s); likewise when the integrator is
 * not at a stop. On success note is the empty string. */
Dop853Status drift_propagator_force_segment(DriftPropagator *p, const DriftForceSegment *segment, char *note,
                                            size_t size);
/* rho, sigma and drift_angle of a sample from its k: two atan2, a hypot and a cross product. */
void drift_sample_geometry(AxisSample *a);
/* The sigma of drift_sample_geometry alone (one atan2): for a caller that needs k and sigma. */
double drift_sample_azimuth(const AxisSample *a);

#endif
