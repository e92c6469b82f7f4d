#include "drift_propagator.h"

#include <math.h>
#include <stdio.h>

double drift_usable_tolerance(double requested, char *note, size_t size) {
    const double tol = requested < DRIFT_TOLERANCE_FLOOR     ? DRIFT_TOLERANCE_FLOOR
                       : requested > DRIFT_TOLERANCE_CEILING ? DRIFT_TOLERANCE_CEILING
                                                             : requested;
    if (size > 0) note[0] = '\0';
    if (tol != requested && size > 0)
        snprintf(note, size, "tolerance %g is outside [%g, %g]; using %g", requested, DRIFT_TOLERANCE_FLOOR,
                 DRIFT_TOLERANCE_CEILING, tol);
    return tol;
}

Dop853Status drift_propagator_init(DriftPropagator *p, const DriftField *field, double rho0, double sigma0,
                                   double tolerance) {
    p->field = *field;
    axis_from_angles(rho0, sigma0, p->k0);
    p->sigma_step_start = p->sigma_step_end = sigma0;
    return dop853_init(&p->ode, 3, 0.0, p->k0, tolerance, tolerance, DRIFT_MAX_STEP, drift_rhs, &p->field);
}

static void fill_sample(const DriftPropagator *p, const double k_raw[3], double sigma_reference, AxisSample *out) {
    for (int i = 0; i < 3; i++) out->k[i] = k_raw[i];
    normalize3(out->k);
    out->rho = axis_polar_distance(out->k);
    out->sigma = axis_azimuth_near(out->k, sigma_reference);
    out->drift_angle = great_circle_angle(out->k, p->k0);
}

Dop853Status drift_propagator_sample(DriftPropagator *p, double tau, AxisSample *out) {
    if (!isfinite(tau)) return DOP853_BAD_ARGUMENT;
    if (tau - p->ode.t > DRIFT_MAX_STEPS_PER_SAMPLE * DRIFT_MAX_STEP) return DOP853_TOO_MANY_STEPS;
    /* far more steps than any accepted parameter set needs: a bound, not a hang */
    const double budget = fmin(DRIFT_STEPS_PER_TAU * (tau - p->ode.t) + DRIFT_MIN_STEP_BUDGET,
                               DRIFT_MAX_STEPS_PER_SAMPLE);
    for (double taken = 0; p->ode.t < tau; taken++) {
        if (taken > budget) return DOP853_TOO_MANY_STEPS;
        Dop853Status status = dop853_step(&p->ode, drift_rhs, &p->field);
        if (status != DOP853_OK) return status;
        p->sigma_step_start = p->sigma_step_end;
        p->sigma_step_end = axis_azimuth_near(p->ode.y, p->sigma_step_start);
    }
    if (!p->ode.has_dense) { /* still at the initial point */
        fill_sample(p, p->k0, p->sigma_step_end, out);
        out->sigma = p->sigma_step_end;
        out->drift_angle = 0.0;
        return DOP853_OK;
    }
    double k[3];
    /* lazy dense output: the 3 extra stages only when tau is inside the step */
    if (tau < p->ode.t) dop853_prepare_dense(&p->ode, drift_rhs, &p->field);
    dop853_dense(&p->ode, tau, k);
    fill_sample(p, k, p->sigma_step_start, out);
    return DOP853_OK;
}
