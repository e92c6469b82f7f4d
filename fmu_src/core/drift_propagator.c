#include "drift_propagator.h"

#include "dop853_step.h"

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

/* On a moving base: drift_rhs at the stage times. */
static void moving_prepare(double t0, double h, void *work) { (void)t0, (void)h, (void)work; }

static void moving_eval(int node, double t, const double *y, double *dydt, void *work) {
    (void)node;
    drift_rhs(t, y, dydt, &((const DriftPropagator *)work)->field);
}

/* The point the integrator stands at: its tau and inertial axis. */
static double current_tau(const DriftPropagator *p) { return p->uses_taylor ? p->taylor.t : p->ode.t; }

static const double *current_axis(const DriftPropagator *p) { return p->uses_taylor ? p->taylor.k : p->ode.y; }

static int has_stepped(const DriftPropagator *p) { return p->uses_taylor ? p->taylor.has_step : p->ode.has_dense; }

static double stop_tau(const DriftPropagator *p) { return p->uses_taylor ? p->taylor.t_stop : p->ode.t_stop; }

double drift_propagator_time(const DriftPropagator *p) { return current_tau(p); }

static Dop853Status propagator_step(DriftPropagator *p) {
    if (p->uses_taylor)
        return drift_taylor_step(&p->taylor, &p->field) == 0 ? DOP853_OK : DOP853_NOT_FINITE;
    if (!dop853_state_valid(&p->ode) || p->ode.n != 3) return DOP853_BAD_ARGUMENT;
    return dop853_step_n(&p->ode, moving_prepare, moving_eval, p, 3);
}

static void propagator_prepare_dense(DriftPropagator *p) {
    if (p->ode.n != 3 || !p->ode.has_dense || p->ode.dense_ready) return;
    dop853_prepare_dense_n(&p->ode, moving_prepare, moving_eval, p, 3);
}

Dop853Status drift_propagator_init(DriftPropagator *p, const DriftField *field, double rho0, double sigma0,
                                   double tolerance) {
    p->field = *field;
    axis_from_angles(rho0, sigma0, p->k0);
    azimuth_anchor_start(p->k0, sigma0, &p->step_end);
    p->step_start = p->step_end;
    p->field_since = 0.0;
    p->uses_taylor = !field->force.on;
    p->stepped = 0;
    drift_taylor_init(&p->taylor, 0.0, p->k0, tolerance);
    /* the moving base's integrator, ready for a first segment (drift_propagator_set_field) */
    return dop853_init(&p->ode, 3, 0.0, p->k0, tolerance, tolerance, DRIFT_MAX_STEP, drift_rhs, &p->field);
}

double drift_sample_azimuth(const AxisSample *a) {
    if (a->initial) return a->anchor.sigma;
    AzimuthAnchor here;
    azimuth_anchor_next(&a->anchor, a->k, &here);
    return azimuth_anchor_sigma(&here);
}

void drift_sample_geometry(AxisSample *a) {
    a->rho = axis_polar_distance(a->k);
    a->sigma = drift_sample_azimuth(a);
    a->drift_angle = a->initial ? 0.0 : great_circle_angle(a->k, a->k0);
}

void drift_propagator_set_stop(DriftPropagator *p, double tau_stop) {
    dop853_set_stop(&p->ode, tau_stop);
    p->taylor.t_stop = tau_stop;
}

Dop853Status drift_propagator_set_field(DriftPropagator *p, const DriftField *field) {
    if (p->stepped && current_tau(p) != stop_tau(p)) return DOP853_BAD_ARGUMENT;
    const int taylor = !field->force.on;
    const double tau = current_tau(p), t_stop = stop_tau(p);
    double k[3];
    for (int i = 0; i < 3; i++) k[i] = current_axis(p)[i];
    p->field = *field;
    p->field_since = tau;
    if (taylor && !p->uses_taylor) {
        drift_taylor_init(&p->taylor, tau, k, p->ode.rtol);
        p->taylor.t_stop = t_stop;
    } else if (!taylor && p->uses_taylor && p->taylor.has_step) {
        /* from a fixed base to a moving one after steps: DOP853 starts afresh from here */
        if (dop853_init(&p->ode, 3, tau, k, p->taylor.tol, p->taylor.tol, DRIFT_MAX_STEP, drift_rhs, &p->field) !=
            DOP853_OK)
            return DOP853_BAD_ARGUMENT;
        dop853_set_stop(&p->ode, t_stop);
    } else if (!taylor) {
        dop853_refresh_derivative(&p->ode, drift_rhs, &p->field);
    }
    p->uses_taylor = taylor;
    return DOP853_OK;
}

static int force_usable(const double f[3]) {
    const double r = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    return isfinite(r) && r > 0;
}

Dop853Status drift_propagator_force_segment(DriftPropagator *p, const DriftForceSegment *segment, char *note,
                                            size_t size) {
    const DriftForceSegment *s = segment;
    const double rate = s->earth_rate;
    double poly[3][3];
    for (int i = 0; i < 3; i++) {
        poly[0][i] = s->f[i];
        poly[1][i] = s->rate[0][i] / rate;
        poly[2][i] = s->rate[1][i] / (rate * rate);
    }
    DriftField field = p->field;
    drift_field_set_force(&field, s->g_ref, s->exponent, s->tau0, (const double(*)[3])poly);
    const double taus[3] = {s->tau0, 0.5 * (s->tau0 + s->tau_end), s->tau_end};
    const double times[3] = {s->t0, 0.5 * (s->t0 + s->t_end), s->t_end};
    if (size > 0) note[0] = '\0';
    for (int j = 0; j < 3; j++) {
        double f[3];
        drift_specific_force(&field, taus[j], f);
        if (force_usable(f)) continue;
        snprintf(note, size,
                 "the specific force (with its derivatives) is (%g, %g, %g) m/s2 at t = %.17g s, but the moving "
                 "base needs it non-zero and finite (free fall is outside the model)",
                 f[0], f[1], f[2], times[j]);
        return DOP853_BAD_ARGUMENT;
    }
    if (drift_propagator_set_field(p, &field) != DOP853_OK) {
        snprintf(note, size, "the integrator is not at the communication point t = %.17g s", s->t0);
        return DOP853_BAD_ARGUMENT;
    }
    drift_propagator_set_stop(p, s->tau_end);
    return DOP853_OK;
}

Dop853Status drift_propagator_sample(DriftPropagator *p, double tau, AxisSample *out) {
    if (!isfinite(tau) || tau > stop_tau(p) || tau < p->field_since) return DOP853_BAD_ARGUMENT;
    if (tau - current_tau(p) > DRIFT_MAX_STEPS_PER_SAMPLE * DRIFT_MAX_STEP) return DOP853_TOO_MANY_STEPS;
    /* far more steps than any accepted parameter set needs: a bound, not a hang */
    const double budget = fmin(DRIFT_STEPS_PER_TAU * (tau - current_tau(p)) + DRIFT_MIN_STEP_BUDGET,
                               DRIFT_MAX_STEPS_PER_SAMPLE);
    for (double taken = 0; current_tau(p) < tau; taken++) {
        if (taken > budget) return DOP853_TOO_MANY_STEPS;
        Dop853Status status = propagator_step(p);
        if (status != DOP853_OK) return status;
        p->stepped = 1;
        p->step_start = p->step_end;
        azimuth_anchor_next(&p->step_start, current_axis(p), &p->step_end);
    }
    for (int i = 0; i < 3; i++) out->k0[i] = p->k0[i];
    out->initial = !p->stepped; /* still at the initial point */
    if (out->initial) {
        for (int i = 0; i < 3; i++) out->k[i] = p->k0[i];
        out->anchor = p->step_end;
    } else if (!has_stepped(p)) { /* where the base changed, before the next step */
        for (int i = 0; i < 3; i++) out->k[i] = current_axis(p)[i];
        out->anchor = p->step_end;
    } else if (p->uses_taylor) {
        drift_taylor_dense(&p->taylor, tau, out->k);
        out->anchor = p->step_start;
    } else {
        /* lazy dense output: the 3 extra stages only when tau is inside the step */
        if (tau < p->ode.t) propagator_prepare_dense(p);
        dop853_dense(&p->ode, tau, out->k);
        out->anchor = p->step_start;
    }
    normalize3(out->k);
    return DOP853_OK;
}
