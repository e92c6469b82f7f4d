/* NGDrift: binds the drift propagator to the variables of the FMU. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "ngdrift_field.h"
#include "ngdrift_noise.h"

static void write_axis(ModelValues *v, const AxisSample *a) {
    v->real[R_k_x] = a->k[0];
    v->real[R_k_y] = a->k[1];
    v->real[R_k_z] = a->k[2];
    v->real[R_mu] = a->k[2];
}

static void write_geometry(ModelValues *v, const AxisSample *a) {
    v->real[R_rho] = a->rho;
    v->real[R_sigma] = a->sigma;
    v->real[R_drift_angle] = a->drift_angle;
}

void ngdrift_field_from_values(const ModelValues *v, DriftField *field) {
    const double m1[DRIFT_HARMONICS] = {v->real[R_m11], v->real[R_m12], v->real[R_m13],
                                        v->real[R_m14], v->real[R_m15], v->real[R_m16]};
    const double m2[DRIFT_HARMONICS] = {v->real[R_m21], v->real[R_m22], v->real[R_m23],
                                        v->real[R_m24], v->real[R_m25], v->real[R_m26]};
    drift_field_init(field, v->real[R_m11], v->real[R_m12], v->real[R_m21], v->real[R_m22], v->real[R_latitude]);
    drift_field_set_harmonics(field, m1, m2);
}

ModelStatus model_initial_outputs(ModelValues *values, const ModelEnv *env) {
    (void)env;
    AxisSample a;
    axis_from_angles(values->real[R_rho0], values->real[R_sigma0], a.k);
    a.rho = values->real[R_rho0];
    a.sigma = values->real[R_sigma0];
    a.drift_angle = 0.0;
    write_axis(values, &a);
    write_geometry(values, &a);
    ngdrift_noise_initial_reading(values, a.k);
    return MODEL_OK;
}

ModelStatus model_initialize(ModelState *state, ModelValues *values, double start_time, int tolerance_defined,
                             double tolerance, const ModelEnv *env) {
    ModelStatus result = ngdrift_noise_check(values, "fmi2ExitInitializationMode", env);
    if (result == MODEL_ERROR) return result;
    char note[200];
    const double tol =
        drift_usable_tolerance(tolerance_defined ? tolerance : values->real[R_tolerance], note, sizeof note);
    if (note[0]) {
        char text[256];
        snprintf(text, sizeof text, "fmi2ExitInitializationMode: %s", note);
        env->log(env, MODEL_LOG_WARNING, text);
        result = MODEL_WARNING;
    }
    state->earth_rate = values->real[R_earth_rate];
    state->start_time = start_time;
    state->geometry_stale = 0;
    state->tau_now = 0.0; /* force_rate stays: derivatives may be set before initialization */
    DriftField field;
    ngdrift_field_from_values(values, &field);
    Dop853Status status = drift_propagator_init(&state->propagator, &field, values->real[R_rho0],
                                                values->real[R_sigma0], tol);
    if (status != DOP853_OK) {
        char text[160];
        snprintf(text, sizeof text, "fmi2ExitInitializationMode: integrator setup failed: %s",
                 dop853_status_message(status));
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    model_initial_outputs(values, env);
    if (ngdrift_noise_initialize(state, values, env) == MODEL_ERROR) return MODEL_ERROR;
    return result;
}

/* ---- the moving base (moving-base.md): f over the step from the inputs and their derivatives */

static const int FORCE_SLOTS[3] = {R_f_x, R_f_y, R_f_z};

/* The field segment over [tau_now, tau_end]: f the quadratic of the inputs and their
 * derivatives (the core's drift_propagator_force_segment); the integrator stops at tau_end. */
static ModelStatus begin_moving_segment(ModelState *state, const ModelValues *v, double tau_end, double t_end,
                                        const ModelEnv *env) {
    DriftForceSegment segment;
    for (int i = 0; i < 3; i++) {
        segment.f[i] = v->real[FORCE_SLOTS[i]];
        segment.rate[0][i] = state->force_rate[0][i];
        segment.rate[1][i] = state->force_rate[1][i];
        state->force_rate[0][i] = state->force_rate[1][i] = 0.0; /* valid for this step only */
    }
    segment.g_ref = v->real[R_g_ref];
    segment.exponent = v->real[R_force_exponent];
    segment.earth_rate = state->earth_rate;
    segment.tau0 = state->tau_now;
    segment.tau_end = tau_end;
    segment.t0 = state->start_time + state->tau_now / state->earth_rate;
    segment.t_end = t_end;
    char note[300];
    if (drift_propagator_force_segment(&state->propagator, &segment, note, sizeof note) == DOP853_OK)
        return MODEL_OK;
    char text[360];
    snprintf(text, sizeof text, "fmi2DoStep: base = moving, inputs f_x, f_y, f_z: %s", note);
    env->log(env, MODEL_LOG_ERROR, text);
    return MODEL_ERROR;
}

ModelStatus model_set_input_derivative(ModelState *state, int input_vr, int order, double value,
                                       const ModelEnv *env) {
    (void)env;
    const int component = input_vr == VR_f_x ? 0 : input_vr == VR_f_y ? 1 : input_vr == VR_f_z ? 2 : -1;
    if (component < 0 || order < 1 || order > 2) return MODEL_ERROR; /* the layer checked both */
    state->force_rate[order - 1][component] = value;
    return MODEL_OK;
}

static ModelStatus sample_failed(const ModelState *state, double t_end, Dop853Status status, const ModelEnv *env) {
    char text[200];
    snprintf(text, sizeof text, "fmi2DoStep: integration to t = %.17g s failed at tau = %.17g: %s", t_end,
             drift_propagator_time(&state->propagator), dop853_status_message(status));
    env->log(env, MODEL_LOG_ERROR, text);
    return MODEL_ERROR;
}

/* The fixed base without pick-off noise and random drift (the defaults): the axis alone,
 * with no field segments to cut, and the reading is k (what the general path below gives
 * then, without its bookkeeping). */
static ModelStatus fixed_quiet_step(ModelState *state, ModelValues *values, double tau, double t_end,
                                    const ModelEnv *env) {
    Dop853Status status = drift_propagator_sample(&state->propagator, tau, &state->sample);
    if (status != DOP853_OK) return sample_failed(state, t_end, status, env);
    write_axis(values, &state->sample);
    ngdrift_noise_quiet_reading(state, values, state->sample.k);
    state->geometry_stale = 1;
    return MODEL_OK;
}

ModelStatus model_do_step(ModelState *state, ModelValues *values, double t_end, const ModelEnv *env) {
    const double tau = state->earth_rate * (t_end - state->start_time);
    const int moving = values->integer[I_base] == BASE_MOVING;
    if (!moving && ngdrift_noise_quiet(state, values)) return fixed_quiet_step(state, values, tau, t_end, env);
    /* On a moving base the step is one segment of f, cut further at the random drift's
     * updates: no integrator step may cross either. */
    if (moving) {
        if (begin_moving_segment(state, values, tau, t_end, env) != MODEL_OK) return MODEL_ERROR;
        drift_propagator_set_stop(&state->propagator, fmin(tau, ngdrift_noise_next_update_tau(state)));
    }
    if (ngdrift_noise_advance(state, values, t_end, env) == MODEL_ERROR) return MODEL_ERROR;
    if (moving) {
        drift_propagator_set_stop(&state->propagator, fmin(tau, ngdrift_noise_next_update_tau(state)));
        state->tau_now = tau;
    }
    AxisSample a;
    Dop853Status status = drift_propagator_sample(&state->propagator, tau, &a);
    if (status != DOP853_OK) return sample_failed(state, t_end, status, env);
    /* the geometry is computed when it is read (most importers read k only) */
    write_axis(values, &a);
    ngdrift_noise_at_point(state, values, &a);
    state->sample = a;
    state->geometry_stale = 1;
    return MODEL_OK;
}

ModelStatus model_prepare_reals(ModelState *state, ModelValues *values, const unsigned int *vr, size_t nvr,
                                const ModelEnv *env) {
    (void)env;
    if (!state->geometry_stale) return MODEL_OK;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_rho || vr[i] == VR_sigma || vr[i] == VR_drift_angle) {
            drift_sample_geometry(&state->sample);
            write_geometry(values, &state->sample);
            state->geometry_stale = 0;
            break;
        }
    }
    return MODEL_OK;
}

ModelStatus model_update_outputs(ModelState *state, ModelValues *values, const ModelEnv *env) {
    (void)state, (void)values, (void)env; /* no inputs, nothing depends on them */
    return MODEL_OK;
}
