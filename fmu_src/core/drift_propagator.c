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

#define TWO_PI 6.283185307179586

/* Below this x^2 + y^2 (as axis_azimuth_near's 1e-14) the azimuth is rounding noise. */
static int on_pole(const double k[2]) { return k[0] * k[0] + k[1] * k[1] < 1e-28; }

/* The continuous azimuth at the anchor's point. */
static double anchor_azimuth(const AzimuthAnchor *a) {
    return a->is_explicit ? a->sigma : atan2(a->xy[1], a->xy[0]) + TWO_PI * a->turns;
}

/* +1 when the shorter way from a to b (in the xy-plane) crosses the negative x axis
 * counterclockwise (atan2 jumps from pi to -pi), -1 clockwise, else 0. atan2's branch cut
 * follows the sign bit of y. Steps turn the axis by far less than pi about xi3. */
static double branch_crossings(const double a[2], const double b[2]) {
    const int a_upper = !signbit(a[1]), b_upper = !signbit(b[1]);
    if (a_upper == b_upper) return 0.0;
    const double cross = a[0] * b[1] - a[1] * b[0];
    if (a_upper && cross > 0) return 1.0;
    if (!a_upper && cross < 0) return -1.0;
    return 0.0;
}

/* The anchor of point k whose azimuth is the one nearest to from's (axis_azimuth_near). */
static void anchor_next(const AzimuthAnchor *from, const double k[3], AzimuthAnchor *to) {
    const double xy[2] = {k[0], k[1]};
    if (!from->is_explicit && !on_pole(xy)) {
        to->turns = from->turns + branch_crossings(from->xy, xy);
        to->is_explicit = 0;
    } else {
        const double sigma = axis_azimuth_near(k, anchor_azimuth(from));
        to->is_explicit = on_pole(xy);
        to->sigma = sigma;
        to->turns = to->is_explicit ? 0.0 : nearbyint((sigma - atan2(xy[1], xy[0])) / TWO_PI);
    }
    to->xy[0] = xy[0];
    to->xy[1] = xy[1];
}

/* Taylor coefficients (-1)^n / (2n+1)! and (-1)^n / (2n)!. With T terms of sin x / x and
 * T + 1 of cos x the first omitted terms are below 2^-56 (relative) for |x| <=
 * SIN_TERMS_REACH[T] (0.99 of (2^-56 (2T+1)!)^(1/2T)): sin x and cos x to rounding. */
static const double SIN_TAYLOR[10] = {1.0, -0.16666666666666666, 0.008333333333333333, -0.0001984126984126984,
                                      2.7557319223985893e-06, -2.505210838544172e-08, 1.6059043836821613e-10,
                                      -7.647163731819816e-13, 2.8114572543455206e-15, -8.22063524662433e-18};
static const double COS_TAYLOR[11] = {1.0, -0.5, 0.041666666666666664, -0.001388888888888889,
                                      2.48015873015873e-05, -2.755731922398589e-07, 2.08767569878681e-09,
                                      -1.1470745597729725e-11, 4.779477332387385e-14, -1.5619206968586225e-16,
                                      4.110317623312165e-19};
static const double SIN_TERMS_REACH[11] = {0.0, 0.0, 0.0, 0.0, 0.0383, 0.1174, 0.2552, 0.4539, 0.7103, 1.0192, 1.3745};

/* The fewest terms for |x| <= x_max (<= 1.3745: DRIFT_MAX_STEP is 1). */
static int taylor_terms(double x_max) {
    int terms = 4;
    while (terms < 10 && x_max > SIN_TERMS_REACH[terms]) terms++;
    return terms;
}

/* sin and cos of x[i], |x[i]| <= x_max, for i < count (the loops run over i innermost, so
 * they vectorise). */
static void sincos_small_n(int count, const double *x, double x_max, double *sin_x, double *cos_x) {
    const int terms = taylor_terms(x_max);
    double z[DOP853_N_NODES];
    for (int i = 0; i < count; i++) {
        z[i] = x[i] * x[i];
        sin_x[i] = SIN_TAYLOR[terms - 1];
        cos_x[i] = COS_TAYLOR[terms];
    }
    for (int n = terms - 1; n >= 0; n--) {
        for (int i = 0; i < count; i++) cos_x[i] = COS_TAYLOR[n] + z[i] * cos_x[i];
        if (n < terms - 1)
            for (int i = 0; i < count; i++) sin_x[i] = SIN_TAYLOR[n] + z[i] * sin_x[i];
    }
    for (int i = 0; i < count; i++) sin_x[i] *= x[i];
}

void drift_sincos_small(double x, double *sin_x, double *cos_x) { sincos_small_n(1, &x, fabs(x), sin_x, cos_x); }

/* dop853_step_n's prepare on a fixed base: the vertical at the nodes of [t0, t0 + h]. The
 * polynomials run over all nodes at once (one loop per coefficient, which vectorises). */
static void fixed_prepare(double t0, double h, void *work) {
    DriftPropagator *p = (DriftPropagator *)work;
    DriftNodes *nodes = &p->nodes;
    if (t0 == nodes->t0 && h == nodes->h) return;
    double x[DOP853_N_NODES], sx[DOP853_N_NODES], cx[DOP853_N_NODES];
    for (int i = 0; i < DOP853_N_NODES; i++) x[i] = dop853_C[i] * h;
    if (h <= DRIFT_MAX_STEP) {
        sincos_small_n(DOP853_N_NODES, x, h, sx, cx); /* every c_i <= 1 */
    } else {
        for (int i = 0; i < DOP853_N_NODES; i++) {
            sx[i] = sin(x[i]);
            cx[i] = cos(x[i]);
        }
    }
    const double c0 = cos(t0), s0 = sin(t0), r = p->field.cos_lat;
    for (int i = 0; i < DOP853_N_NODES; i++) {
        nodes->ux[i] = r * (c0 * cx[i] - s0 * sx[i]);
        nodes->uy[i] = r * (s0 * cx[i] + c0 * sx[i]);
    }
    nodes->t0 = t0;
    nodes->h = h;
}

/* dop853_step_n's eval on a fixed base: the field at a node with its vertical from fixed_prepare. */
static inline void fixed_eval(int node, double t, const double *y, double *dydt, void *work) {
    const DriftPropagator *p = (const DriftPropagator *)work;
    (void)t;
    drift_rhs_fixed(&p->field, p->nodes.ux[node], p->nodes.uy[node], p->field.sin_lat, y, dydt);
}

/* On a moving base: drift_rhs at the stage times. */
static void moving_prepare(double t0, double h, void *work) { (void)t0, (void)h, (void)work; }

static void moving_eval(int node, double t, const double *y, double *dydt, void *work) {
    (void)node;
    drift_rhs(t, y, dydt, &((const DriftPropagator *)work)->field);
}

static Dop853Status propagator_step(DriftPropagator *p) {
    if (!dop853_state_valid(&p->ode) || p->ode.n != 3) return DOP853_BAD_ARGUMENT;
    if (p->field.force.on) return dop853_step_n(&p->ode, moving_prepare, moving_eval, p, 3);
    return dop853_step_n(&p->ode, fixed_prepare, fixed_eval, p, 3);
}

static void propagator_prepare_dense(DriftPropagator *p) {
    if (p->ode.n != 3 || !p->ode.has_dense || p->ode.dense_ready) return;
    if (p->field.force.on)
        dop853_prepare_dense_n(&p->ode, moving_prepare, moving_eval, p, 3);
    else
        dop853_prepare_dense_n(&p->ode, fixed_prepare, fixed_eval, p, 3);
}

Dop853Status drift_propagator_init(DriftPropagator *p, const DriftField *field, double rho0, double sigma0,
                                   double tolerance) {
    p->field = *field;
    axis_from_angles(rho0, sigma0, p->k0);
    p->step_end.xy[0] = p->k0[0];
    p->step_end.xy[1] = p->k0[1];
    p->step_end.turns = 0.0;
    p->step_end.sigma = sigma0;
    p->step_end.is_explicit = 1;
    p->step_start = p->step_end;
    p->field_since = 0.0;
    p->nodes.t0 = p->nodes.h = 0.0;
    return dop853_init(&p->ode, 3, 0.0, p->k0, tolerance, tolerance, DRIFT_MAX_STEP, drift_rhs, &p->field);
}

double drift_sample_azimuth(const AxisSample *a) {
    if (a->initial) return a->anchor.sigma;
    AzimuthAnchor here;
    anchor_next(&a->anchor, a->k, &here);
    return anchor_azimuth(&here);
}

void drift_sample_geometry(AxisSample *a) {
    a->rho = axis_polar_distance(a->k);
    a->sigma = drift_sample_azimuth(a);
    a->drift_angle = a->initial ? 0.0 : great_circle_angle(a->k, a->k0);
}

void drift_propagator_set_stop(DriftPropagator *p, double tau_stop) { dop853_set_stop(&p->ode, tau_stop); }

Dop853Status drift_propagator_set_field(DriftPropagator *p, const DriftField *field) {
    if (p->ode.has_dense && p->ode.t != p->ode.t_stop) return DOP853_BAD_ARGUMENT;
    p->field = *field;
    p->field_since = p->ode.t;
    p->nodes.t0 = p->nodes.h = 0.0; /* the latitude may differ */
    dop853_refresh_derivative(&p->ode, drift_rhs, &p->field);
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
    if (!isfinite(tau) || tau > p->ode.t_stop || tau < p->field_since) return DOP853_BAD_ARGUMENT;
    if (tau - p->ode.t > DRIFT_MAX_STEPS_PER_SAMPLE * DRIFT_MAX_STEP) return DOP853_TOO_MANY_STEPS;
    /* far more steps than any accepted parameter set needs: a bound, not a hang */
    const double budget = fmin(DRIFT_STEPS_PER_TAU * (tau - p->ode.t) + DRIFT_MIN_STEP_BUDGET,
                               DRIFT_MAX_STEPS_PER_SAMPLE);
    for (double taken = 0; p->ode.t < tau; taken++) {
        if (taken > budget) return DOP853_TOO_MANY_STEPS;
        Dop853Status status = propagator_step(p);
        if (status != DOP853_OK) return status;
        p->step_start = p->step_end;
        anchor_next(&p->step_start, p->ode.y, &p->step_end);
    }
    for (int i = 0; i < 3; i++) out->k0[i] = p->k0[i];
    out->initial = !p->ode.has_dense; /* still at the initial point */
    if (out->initial) {
        for (int i = 0; i < 3; i++) out->k[i] = p->k0[i];
        out->anchor = p->step_end;
    } else {
        /* lazy dense output: the 3 extra stages only when tau is inside the step */
        if (tau < p->ode.t) propagator_prepare_dense(p);
        dop853_dense(&p->ode, tau, out->k);
        out->anchor = p->step_start;
    }
    normalize3(out->k);
    return DOP853_OK;
}
