/* NGCompensator: binds the prediction methods to the variables of the FMU. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "vehicle_route.h" /* VEHICLE_POLE_MARGIN */

/* Methods 1-3 on a moving base: the vertical must turn in xi at least this fraction of the
 * Earth's rate for the averaging over its turn (a vehicle flying west at high latitude can
 * stop it: no fast variable is left). */
#define MOVING_MIN_PHASE_RATE 0.5

static void estimate_from_values(const ModelValues *v, DriftEstimate *p) {
    p->m11 = v->real[R_m11];
    p->m12 = v->real[R_m12];
    p->m21 = v->real[R_m21];
    p->m22 = v->real[R_m22];
    /* on a moving base the position's latitude at the start (regime, mu_star) */
    p->latitude = v->integer[I_base] == BASE_MOVING ? v->real[R_nav_latitude] : v->real[R_latitude];
    p->rho0 = v->real[R_rho0];
    p->sigma0 = v->real[R_sigma0];
    const int higher1[4] = {R_m13, R_m14, R_m15, R_m16}, higher2[4] = {R_m23, R_m24, R_m25, R_m26};
    for (int j = 0; j < 4; j++) {
        p->m1h[j] = v->real[higher1[j]];
        p->m2h[j] = v->real[higher2[j]];
    }
}

/* The angle between the measured axis (as set) and the predicted axis now. */
static void update_residual(ModelValues *v) {
    double measured[3] = {v->real[R_k_meas_x], v->real[R_k_meas_y], v->real[R_k_meas_z]};
    const double predicted[3] = {v->real[R_k_hat_x], v->real[R_k_hat_y], v->real[R_k_hat_z]};
    normalize3(measured); /* a zero vector stays zero and gives residual 0 */
    v->real[R_residual] = great_circle_angle(measured, predicted);
}

static void write_derived(ModelValues *v) {
    const double k[3] = {v->real[R_k_hat_x], v->real[R_k_hat_y], v->real[R_k_hat_z]};
    v->real[R_rho_hat] = axis_polar_distance(k);
    update_residual(v);
}

static void write_prediction(ModelValues *v, const double k[3], double sigma) {
    v->real[R_k_hat_x] = k[0];
    v->real[R_k_hat_y] = k[1];
    v->real[R_k_hat_z] = k[2];
    v->real[R_sigma_hat] = sigma;
}

static void write_regime(ModelValues *v, const FirstApproximation *fa) {
    v->integer[I_regime] = first_approximation_regime(fa);
    v->real[R_mu_star] = first_approximation_mu_star(fa);
}

/* ---- base = moving ---------------------------------------------------------------- */

/* The specific-force inputs; 0 (with a logged error) if the force is zero. */
static int read_force(const ModelValues *v, double f[3], double *magnitude, const char *function,
                      const ModelEnv *env) {
    f[0] = v->real[R_f_x];
    f[1] = v->real[R_f_y];
    f[2] = v->real[R_f_z];
    *magnitude = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    if (*magnitude > 0.0 && isfinite(*magnitude)) return 1;
    char text[320];
    snprintf(text, sizeof text,
             "%s: base = moving needs a specific force (f_x, f_y, f_z) = (%g, %g, %g) m/s2 with 0 < |f| < inf "
             "(free fall is outside the model)",
             function, f[0], f[1], f[2]);
    env->log(env, MODEL_LOG_ERROR, text);
    return 0;
}

/* The vertical of the step from the current communication point: the latitude and phase of
 * the specific force the position implies (the ellipsoid normal tilted by the Coriolis and
 * transport terms of the vehicle's velocity), their rates (per tau) from the first-order
 * input derivatives of nav_latitude, nav_longitude set at this point, else from the
 * previous point (0 at the first step), and the torque's scale from the same force (the
 * measured f, which carries the waves, is used by numerical only). */
static int moving_vertical(const ModelState *state, const ModelValues *v, MovingVertical *out,
                           const char *function, const ModelEnv *env) {
    const double latitude = v->real[R_nav_latitude], longitude = v->real[R_nav_longitude];
    double latitude_rate = 0.0, longitude_rate = 0.0;
    if (state->have_previous && state->tau_now > state->tau_previous) {
        const double dtau = state->tau_now - state->tau_previous;
        latitude_rate = (latitude - state->latitude_previous) / dtau;
        longitude_rate = (longitude - state->longitude_previous) / dtau;
    }
    if (state->position_rate_given & 1) latitude_rate = state->input_rate[0][3] / state->earth_rate;
    if (state->position_rate_given & 2) longitude_rate = state->input_rate[0][4] / state->earth_rate;
    if (!(cos(latitude) > VEHICLE_POLE_MARGIN)) {
        char text[320];
        snprintf(text, sizeof text,
                 "%s: nav_latitude = %.17g rad is within %g rad of a geographic pole, where the vertical's phase "
                 "(the longitude) is undefined: methods first, improved, second need |nav_latitude| < pi/2 - %g; "
                 "use method numerical",
                 function, latitude, VEHICLE_POLE_MARGIN, VEHICLE_POLE_MARGIN);
        env->log(env, MODEL_LOG_ERROR, text);
        return 0;
    }
    double n, m, tilt_north, tilt_east, magnitude;
    wgs84_radii(latitude, &n, &m);
    navigation_specific_force(latitude, latitude_rate * state->earth_rate * m,
                              longitude_rate * state->earth_rate * n * cos(latitude), state->earth_rate, &tilt_north,
                              &tilt_east, &magnitude);
    out->tau = state->tau_now;
    out->latitude = latitude + tilt_north;
    out->latitude_rate = latitude_rate;
    out->phase = state->tau_now + (longitude - state->longitude0) + tilt_east / cos(latitude);
    out->phase_rate = 1.0 + longitude_rate;
    out->scale = pow(magnitude / state->g_ref, state->force_exponent);
    if (out->phase_rate >= MOVING_MIN_PHASE_RATE) return 1;
    char text[320];
    snprintf(text, sizeof text,
             "%s: the vertical turns at 1 + lambda'/U = %g of the Earth's rate (nav_longitude changes by %g rad "
             "per rad of the Earth's turn): methods first, improved, second average over that turn and need "
             "it >= %g; use method numerical",
             function, out->phase_rate, longitude_rate, MOVING_MIN_PHASE_RATE);
    env->log(env, MODEL_LOG_ERROR, text);
    return 0;
}

static ModelStatus moving_initialize(ModelState *state, ModelValues *values, const DriftEstimate *p, double tol,
                                     const ModelEnv *env) {
    const char *function = "fmi2ExitInitializationMode";
    char text[320];
    state->g_ref = values->real[R_g_ref];
    state->force_exponent = values->real[R_force_exponent];
    state->longitude0 = values->real[R_nav_longitude];
    state->tau_now = 0.0;
    state->have_previous = 0;
    double f[3], magnitude;
    if (!read_force(values, f, &magnitude, function, env)) return MODEL_ERROR;
    Dop853Status status = DOP853_OK;
    if (state->method == COMPENSATIONMETHOD_NUMERICAL) {
        DriftField field;
        double m1[6], m2[6];
        const double poly[3][3] = {{f[0], f[1], f[2]}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}};
        drift_estimate_harmonics(p, m1, m2);
        drift_field_init(&field, p->m11, p->m12, p->m21, p->m22, p->latitude);
        drift_field_set_harmonics(&field, m1, m2);
        drift_field_set_force(&field, state->g_ref, state->force_exponent, 0.0, poly);
        status = drift_propagator_init(&state->numerical, &field, p->rho0, p->sigma0, tol);
    } else if (state->method != COMPENSATIONMETHOD_NONE) {
        if (drift_estimate_has_harmonics(p)) {
            snprintf(text, sizeof text,
                     "%s: on a moving base (base = moving) methods first, improved and second take m11, m12, m21, "
                     "m22 only: set m13 ... m26 to 0, or method = numerical",
                     function);
            env->log(env, MODEL_LOG_ERROR, text);
            return MODEL_ERROR;
        }
        MovingVertical v0;
        if (!moving_vertical(state, values, &v0, function, env)) return MODEL_ERROR;
        status = moving_compensator_init(&state->moving_methods, state->method, p, &v0, tol);
    }
    if (status != DOP853_OK) {
        snprintf(text, sizeof text, "%s: setup of method %d on the moving base failed: %s", function,
                 state->method, dop853_status_message(status));
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* The inputs whose time derivatives the model keeps, in input_rate's column order. */
static const int RATED_INPUTS[5] = {VR_f_x, VR_f_y, VR_f_z, VR_nav_latitude, VR_nav_longitude};

/* numerical's field segment over the step, as NGDrift's: f the quadratic of the inputs f and
 * their derivatives set at this communication point (held without them). */
static ModelStatus numerical_segment(ModelState *state, const double f[3], double tau, double t_end,
                                     const ModelEnv *env) {
    DriftForceSegment segment;
    for (int i = 0; i < 3; i++) {
        segment.f[i] = f[i];
        segment.rate[0][i] = state->input_rate[0][i];
        segment.rate[1][i] = state->input_rate[1][i];
    }
    segment.g_ref = state->g_ref;
    segment.exponent = state->force_exponent;
    segment.earth_rate = state->earth_rate;
    segment.tau0 = state->tau_now;
    segment.tau_end = tau;
    segment.t0 = state->start_time + state->tau_now / state->earth_rate;
    segment.t_end = t_end;
    char note[300];
    if (drift_propagator_force_segment(&state->numerical, &segment, note, sizeof note) == DOP853_OK)
        return MODEL_OK;
    char text[360];
    snprintf(text, sizeof text, "fmi2DoStep: base = moving, inputs f_x, f_y, f_z: %s", note);
    env->log(env, MODEL_LOG_ERROR, text);
    return MODEL_ERROR;
}

/* One step on the moving base: the inputs of the current communication point hold over it,
 * or (numerical) f follows their derivatives. */
static ModelStatus moving_do_step(ModelState *state, ModelValues *values, double tau, double t_end, double k[3],
                                  double *sigma, Dop853Status *status, const ModelEnv *env) {
    const char *function = "fmi2DoStep";
    double f[3], magnitude;
    if (state->method == COMPENSATIONMETHOD_NONE) {
        axis_from_angles(state->first.p.rho0, state->first.p.sigma0, k);
        return MODEL_OK;
    }
    if (!read_force(values, f, &magnitude, function, env)) return MODEL_ERROR;
    if (state->method == COMPENSATIONMETHOD_NUMERICAL) {
        if (numerical_segment(state, f, tau, t_end, env) != MODEL_OK) return MODEL_ERROR;
        AxisSample a;
        *status = drift_propagator_sample(&state->numerical, tau, &a);
        if (*status == DOP853_OK) drift_sample_geometry(&a);
        for (int i = 0; i < 3; i++) k[i] = a.k[i];
        *sigma = a.sigma;
    } else {
        MovingVertical v;
        if (!moving_vertical(state, values, &v, function, env)) return MODEL_ERROR;
        *status = moving_compensator_set_vertical(&state->moving_methods, &v);
        if (*status != DOP853_OK) return MODEL_OK;
        *status = moving_compensator_axis(&state->moving_methods, tau, k, sigma);
    }
    if (*status != DOP853_OK) return MODEL_OK;
    state->have_previous = 1;
    state->tau_previous = state->tau_now;
    state->latitude_previous = values->real[R_nav_latitude];
    state->longitude_previous = values->real[R_nav_longitude];
    state->tau_now = tau;
    return MODEL_OK;
}

ModelStatus model_initial_outputs(ModelValues *values, const ModelEnv *env) {
    (void)env;
    DriftEstimate p;
    estimate_from_values(values, &p);
    FirstApproximation fa;
    first_approximation_init(&fa, &p);
    double k0[3];
    axis_from_angles(p.rho0, p.sigma0, k0);
    write_prediction(values, k0, p.sigma0);
    write_derived(values);
    write_regime(values, &fa);
    return MODEL_OK;
}

ModelStatus model_initialize(ModelState *state, ModelValues *values, double start_time, int tolerance_defined,
                             double tolerance, const ModelEnv *env) {
    ModelStatus result = MODEL_OK;
    char note[200], text[256];
    const double tol =
        drift_usable_tolerance(tolerance_defined ? tolerance : values->real[R_tolerance], note, sizeof note);
    if (note[0]) {
        snprintf(text, sizeof text, "fmi2ExitInitializationMode: %s", note);
        env->log(env, MODEL_LOG_WARNING, text);
        result = MODEL_WARNING;
    }
    DriftEstimate p;
    estimate_from_values(values, &p);
    state->method = values->integer[I_method];
    state->moving = values->integer[I_base] == BASE_MOVING;
    state->earth_rate = values->real[R_earth_rate];
    state->start_time = start_time;
    state->sigma_hat = p.sigma0;
    state->pole_reported = 0;
    state->derived_stale = 0;
    state->sigma_stale = 0;
    first_approximation_init(&state->first, &p);
    Dop853Status status = DOP853_OK;
    state->tau_now = 0.0;
    state->have_previous = 0;
    if (state->moving) {
        if (moving_initialize(state, values, &p, tol, env) == MODEL_ERROR) return MODEL_ERROR;
    } else if (state->method == COMPENSATIONMETHOD_SECOND) {
        status = second_approximation_init(&state->second, &p, tol);
    } else if (state->method == COMPENSATIONMETHOD_NUMERICAL) {
        DriftField field;
        double m1[6], m2[6];
        drift_estimate_harmonics(&p, m1, m2);
        drift_field_init(&field, p.m11, p.m12, p.m21, p.m22, p.latitude);
        drift_field_set_harmonics(&field, m1, m2);
        status = drift_propagator_init(&state->numerical, &field, p.rho0, p.sigma0, tol);
    }
    if (status != DOP853_OK) {
        snprintf(text, sizeof text, "fmi2ExitInitializationMode: setup of method %d failed: %s", state->method,
                 dop853_status_message(status));
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    model_initial_outputs(values, env);
    return result;
}

/* One step on the fixed base: the closed forms and integrators of each method. */
static Dop853Status fixed_do_step(ModelState *state, double tau, double t_end, double k[3], double *sigma,
                                  const ModelEnv *env) {
    Dop853Status status = DOP853_OK;
    switch (state->method) {
    case COMPENSATIONMETHOD_NONE:
        axis_from_angles(state->first.p.rho0, state->first.p.sigma0, k);
        break;
    case COMPENSATIONMETHOD_FIRST:
        first_approximation_axis(&state->first, tau, k, sigma);
        break;
    case COMPENSATIONMETHOD_IMPROVED:
        if (improved_first_approximation_axis(&state->first, tau, k, sigma) && !state->pole_reported) {
            char text[256];
            snprintf(text, sizeof text,
                     "fmi2DoStep: at t = %.17g s the axis of (3.1) is at a pole, where the 1/nu terms of the "
                     "improved first approximation are singular; their regular limit is used (reported once)",
                     t_end);
            env->log(env, MODEL_LOG_INFO, text);
            state->pole_reported = 1;
        }
        break;
    case COMPENSATIONMETHOD_SECOND:
        /* the azimuth (an atan2, a quarter of the method's cost an output) when it is read */
        status = second_approximation_axis(&state->second, tau, k, NULL);
        state->sigma_stale = 1;
        break;
    case COMPENSATIONMETHOD_NUMERICAL: {
        AxisSample a;
        status = drift_propagator_sample(&state->numerical, tau, &a);
        if (status != DOP853_OK) break;
        for (int i = 0; i < 3; i++) k[i] = a.k[i];
        *sigma = drift_sample_azimuth(&a); /* rho_hat from k when it is read */
        break;
    }
    default:
        status = DOP853_BAD_ARGUMENT;
    }
    return status;
}

ModelStatus model_do_step(ModelState *state, ModelValues *values, double t_end, const ModelEnv *env) {
    const double tau = state->earth_rate * (t_end - state->start_time);
    double k[3];
    double sigma = state->sigma_hat;
    Dop853Status status = DOP853_OK;
    if (!state->moving)
        status = fixed_do_step(state, tau, t_end, k, &sigma, env);
    else if (moving_do_step(state, values, tau, t_end, k, &sigma, &status, env) == MODEL_ERROR)
        return MODEL_ERROR;
    for (int i = 0; i < 5; i++) state->input_rate[0][i] = state->input_rate[1][i] = 0.0; /* this step only */
    state->position_rate_given = 0;
    if (status != DOP853_OK) {
        char text[256];
        snprintf(text, sizeof text, "fmi2DoStep: prediction at t = %.17g s failed (method %d): %s", t_end,
                 state->method, dop853_status_message(status));
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    state->sigma_hat = sigma;
    write_prediction(values, k, sigma);
    state->derived_stale = 1; /* rho_hat and residual when they are read */
    return MODEL_OK;
}

ModelStatus model_prepare_reals(ModelState *state, ModelValues *values, const unsigned int *vr, size_t nvr,
                                const ModelEnv *env) {
    (void)env;
    for (size_t i = 0; state->sigma_stale && i < nvr; i++) {
        if (vr[i] == VR_sigma_hat) {
            state->sigma_hat = values->real[R_sigma_hat] = second_approximation_sigma(&state->second);
            state->sigma_stale = 0;
        }
    }
    if (!state->derived_stale) return MODEL_OK;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_rho_hat || vr[i] == VR_residual) {
            write_derived(values);
            state->derived_stale = 0;
            break;
        }
    }
    return MODEL_OK;
}

ModelStatus model_update_outputs(ModelState *state, ModelValues *values, const ModelEnv *env) {
    (void)values, (void)env;
    /* the inputs are the measurement at the current communication point: the residual
     * follows them when it is read */
    state->derived_stale = 1;
    return MODEL_OK;
}

ModelStatus model_set_input_derivative(ModelState *state, int input_vr, int order, double value,
                                       const ModelEnv *env) {
    (void)env;
    if (order < 1 || order > 2) return MODEL_ERROR; /* the layer checked it */
    for (int i = 0; i < 5; i++) {
        if (input_vr != RATED_INPUTS[i]) continue;
        state->input_rate[order - 1][i] = value;
        if (i >= 3 && order == 1) state->position_rate_given |= 1 << (i - 3);
    }
    /* k_meas: the measurement is compared with the prediction at its own instant only */
    return MODEL_OK;
}
