/* NGCompensator: binds the prediction methods to the variables of the FMU. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"

static void estimate_from_values(const ModelValues *v, DriftEstimate *p) {
    p->m11 = v->real[R_m11];
    p->m12 = v->real[R_m12];
    p->m21 = v->real[R_m21];
    p->m22 = v->real[R_m22];
    p->latitude = v->real[R_latitude];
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
    state->earth_rate = values->real[R_earth_rate];
    state->start_time = start_time;
    state->sigma_hat = p.sigma0;
    state->pole_reported = 0;
    state->derived_stale = 0;
    first_approximation_init(&state->first, &p);
    Dop853Status status = DOP853_OK;
    if (state->method == COMPENSATIONMETHOD_SECOND) {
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

ModelStatus model_do_step(ModelState *state, ModelValues *values, double t_end, const ModelEnv *env) {
    const double tau = state->earth_rate * (t_end - state->start_time);
    double k[3];
    double sigma = state->sigma_hat;
    Dop853Status status = DOP853_OK;
    switch (state->method) {
    case COMPENSATIONMETHOD_NONE:
        axis_from_angles(state->first.p.rho0, state->first.p.sigma0, k);
        break;
    case COMPENSATIONMETHOD_FIRST:
        first_approximation_axis(&state->first, tau, k, &sigma);
        break;
    case COMPENSATIONMETHOD_IMPROVED:
        if (improved_first_approximation_axis(&state->first, tau, k, &sigma) && !state->pole_reported) {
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
        status = second_approximation_axis(&state->second, tau, k, &sigma);
        break;
    case COMPENSATIONMETHOD_NUMERICAL: {
        AxisSample a;
        status = drift_propagator_sample(&state->numerical, tau, &a);
        if (status == DOP853_OK) drift_sample_geometry(&a);
        for (int i = 0; i < 3; i++) k[i] = a.k[i];
        sigma = a.sigma;
        break;
    }
    default:
        status = DOP853_BAD_ARGUMENT;
    }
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
