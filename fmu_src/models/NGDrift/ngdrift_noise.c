/* NGDrift's pick-off readings and the random drift of its coefficients (calibration.md).
 *
 * Reading n is taken at start + n T_p (T_p = pickoff_period; with T_p = 0 at the n-th
 * communication point) from the true axis there, its noise a pure function of (seed, n);
 * k_meas shows the latest reading at or before the communication point. Each of the 12
 * coefficients m_ij carries a Gauss-Markov perturbation of its own stream, constant over
 * [start + n T_m, start + (n + 1) T_m) and updated exactly at those instants, where the
 * integrator stops and restarts with the new field. Only the readings that k_meas shows
 * are computed (the latest of a step), so a short T_p costs nothing. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "ngdrift_noise.h"

/* Below this pick-off period (s) the reading index of a long run would leave the exact
 * integers of a double. */
#define MIN_PICKOFF_PERIOD 1e-3
#define MAX_INDEX 4503599627370496.0 /* 2^52 */
/* Work bound of one step: each random-drift update restarts the integrator (as
 * DRIFT_MAX_STEPS_PER_SAMPLE bounds the integrator's steps). */
#define MAX_UPDATES_PER_STEP 1e6

static void write_reading(ModelValues *v, const double k_meas[3]) {
    v->real[R_k_meas_x] = k_meas[0];
    v->real[R_k_meas_y] = k_meas[1];
    v->real[R_k_meas_z] = k_meas[2];
}

static void take_reading(const ModelValues *v, const NoiseState *n, const double k[3], uint64_t index,
                         double k_meas[3]) {
    noise_reading(k, v->real[R_pickoff_noise], v->real[R_pickoff_resolution], n->seed, index, k_meas);
}

static uint64_t seed_of(const ModelValues *v) { return (uint64_t)(uint32_t)v->integer[I_seed]; }

ModelStatus ngdrift_noise_check(const ModelValues *v, const char *function, const ModelEnv *env) {
    const double period = v->real[R_pickoff_period];
    if (period > 0 && period < MIN_PICKOFF_PERIOD) {
        char text[200];
        snprintf(text, sizeof text, "%s: pickoff_period = %.17g s is out of range; valid values 0 or [%g, +inf] s",
                 function, period, MIN_PICKOFF_PERIOD);
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

void ngdrift_noise_initial_reading(ModelValues *v, const double k0[3]) {
    double k_meas[3];
    noise_reading(k0, v->real[R_pickoff_noise], v->real[R_pickoff_resolution], seed_of(v), 0, k_meas);
    write_reading(v, k_meas);
}

/* The field of the nominal coefficients in v plus the perturbations, on the base of the
 * field in force. */
static void perturbed_field(const ModelValues *v, const NoiseState *n, const DriftField *base, DriftField *out) {
    static const int m1_slots[DRIFT_HARMONICS] = {R_m11, R_m12, R_m13, R_m14, R_m15, R_m16};
    static const int m2_slots[DRIFT_HARMONICS] = {R_m21, R_m22, R_m23, R_m24, R_m25, R_m26};
    double m1[DRIFT_HARMONICS], m2[DRIFT_HARMONICS];
    for (int j = 0; j < DRIFT_HARMONICS; j++) {
        m1[j] = v->real[m1_slots[j]] + n->delta[j];
        m2[j] = v->real[m2_slots[j]] + n->delta[DRIFT_HARMONICS + j];
    }
    *out = *base;
    drift_field_set_harmonics(out, m1, m2);
}

static double update_tau(const ModelState *s, uint64_t update) {
    return s->earth_rate * ((double)update * s->noise.update_period);
}

double ngdrift_noise_next_update_tau(const ModelState *state) {
    return state->noise.drift_on ? update_tau(state, state->noise.update + 1) : HUGE_VAL;
}

ModelStatus ngdrift_noise_initialize(ModelState *state, ModelValues *v, const ModelEnv *env) {
    NoiseState *n = &state->noise;
    n->seed = seed_of(v);
    n->pickoff_period = v->real[R_pickoff_period];
    n->reading = 0;
    n->update = 0;
    n->update_period = v->real[R_coefficient_noise_period];
    n->drift_on = v->real[R_coefficient_noise] > 0;
    gauss_markov_init(&n->drift, v->real[R_coefficient_noise], n->update_period,
                      v->real[R_coefficient_correlation_time]);
    for (int i = 0; i < 2 * DRIFT_HARMONICS; i++)
        n->delta[i] = n->drift_on ? gauss_markov_first(&n->drift, n->seed, NOISE_STREAM_COEFFICIENT(i)) : 0.0;
    ngdrift_noise_initial_reading(v, state->propagator.k0);
    if (!n->drift_on) return MODEL_OK;
    DriftField field;
    perturbed_field(v, n, &state->propagator.field, &field);
    if (drift_propagator_set_field(&state->propagator, &field) != DOP853_OK) {
        env->log(env, MODEL_LOG_ERROR, "fmi2ExitInitializationMode: the random drift could not be set");
        return MODEL_ERROR;
    }
    drift_propagator_set_stop(&state->propagator, update_tau(state, 1));
    return MODEL_OK;
}

/* The index of the latest instant n T at or before the elapsed time e (exact products). */
static double latest_index(double e, double period) {
    double n = floor(e / period);
    if ((n + 1) * period <= e) n += 1;
    else if (n > 0 && n * period > e) n -= 1;
    return n;
}

static ModelStatus failed(const ModelState *s, const char *what, double t, Dop853Status status,
                          const ModelEnv *env) {
    char text[240];
    snprintf(text, sizeof text, "fmi2DoStep: %s at t = %.17g s failed at tau = %.17g: %s", what, t,
             drift_propagator_time(&s->propagator), dop853_status_message(status));
    env->log(env, MODEL_LOG_ERROR, text);
    return MODEL_ERROR;
}

static ModelStatus reading_at(ModelState *s, ModelValues *v, uint64_t index, const ModelEnv *env) {
    const double e = (double)index * s->noise.pickoff_period;
    AxisSample a;
    const Dop853Status status = drift_propagator_sample(&s->propagator, s->earth_rate * e, &a);
    if (status != DOP853_OK) return failed(s, "the pick-off reading", s->start_time + e, status, env);
    double k_meas[3];
    take_reading(v, &s->noise, a.k, index, k_meas);
    write_reading(v, k_meas);
    s->noise.reading = index;
    return MODEL_OK;
}

/* The next coefficient update: the axis brought to its instant, the new perturbations, the
 * field from there on, and the stop at the update after it. */
static ModelStatus next_update(ModelState *s, ModelValues *v, const ModelEnv *env) {
    NoiseState *n = &s->noise;
    AxisSample a;
    Dop853Status status = drift_propagator_sample(&s->propagator, update_tau(s, n->update + 1), &a);
    if (status != DOP853_OK)
        return failed(s, "the random drift update", s->start_time + (double)(n->update + 1) * n->update_period,
                      status, env);
    for (int i = 0; i < 2 * DRIFT_HARMONICS; i++)
        n->delta[i] = gauss_markov_next(&n->drift, n->delta[i], n->seed, NOISE_STREAM_COEFFICIENT(i), n->update);
    n->update += 1;
    DriftField field;
    perturbed_field(v, n, &s->propagator.field, &field);
    status = drift_propagator_set_field(&s->propagator, &field);
    if (status != DOP853_OK) return failed(s, "the random drift update", s->start_time, status, env);
    drift_propagator_set_stop(&s->propagator, update_tau(s, n->update + 1));
    return MODEL_OK;
}

ModelStatus ngdrift_noise_advance(ModelState *state, ModelValues *v, double t_end, const ModelEnv *env) {
    NoiseState *n = &state->noise;
    const double e_end = t_end - state->start_time;
    double latest = 0.0;
    if (n->pickoff_period > 0) {
        latest = latest_index(e_end, n->pickoff_period);
        if (latest > MAX_INDEX) {
            char text[200];
            snprintf(text, sizeof text, "fmi2DoStep: t = %.17g s is more than 2^52 pick-off periods (%.17g s) "
                     "after the start", t_end, n->pickoff_period);
            env->log(env, MODEL_LOG_ERROR, text);
            return MODEL_ERROR;
        }
    }
    int reading_due = latest > (double)n->reading;
    const double updates = n->drift_on ? floor(e_end / n->update_period) - (double)n->update : 0.0;
    if (updates > MAX_UPDATES_PER_STEP) {
        char text[240];
        snprintf(text, sizeof text, "fmi2DoStep: the step to t = %.17g s crosses %.0f updates of the random drift "
                 "(coefficient_noise_period = %.17g s); at most %.0f per step", t_end, updates, n->update_period,
                 MAX_UPDATES_PER_STEP);
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    while (n->drift_on && (double)(n->update + 1) * n->update_period <= e_end) {
        if (reading_due && latest * n->pickoff_period <= (double)(n->update + 1) * n->update_period) {
            if (reading_at(state, v, (uint64_t)latest, env) != MODEL_OK) return MODEL_ERROR;
            reading_due = 0;
        }
        if (next_update(state, v, env) != MODEL_OK) return MODEL_ERROR;
    }
    if (reading_due) return reading_at(state, v, (uint64_t)latest, env);
    return MODEL_OK;
}

int ngdrift_noise_quiet(const ModelState *state, const ModelValues *v) {
    /* the values the general path reads: the period and the drift as initialised */
    return state->noise.pickoff_period == 0.0 && !state->noise.drift_on && v->real[R_pickoff_noise] == 0.0 &&
           v->real[R_pickoff_resolution] == 0.0;
}

void ngdrift_noise_quiet_reading(ModelState *state, ModelValues *v, const double k[3]) {
    state->noise.reading += 1;
    write_reading(v, k); /* noise_reading with no noise and no resolution: k itself */
}

void ngdrift_noise_at_point(ModelState *state, ModelValues *v, const AxisSample *a) {
    NoiseState *n = &state->noise;
    if (n->pickoff_period > 0) return;
    n->reading += 1;
    double k_meas[3];
    take_reading(v, n, a->k, n->reading, k_meas);
    write_reading(v, k_meas);
}

ModelStatus ngdrift_noise_me_check(const ModelValues *v, const ModelEnv *env) {
    static const struct {
        int slot;
        const char *name, *unit;
    } cs_only[] = {{R_pickoff_noise, "pickoff_noise", " rad"},
                   {R_pickoff_period, "pickoff_period", " s"},
                   {R_pickoff_resolution, "pickoff_resolution", " rad"},
                   {R_coefficient_noise, "coefficient_noise", ""}};
    for (size_t i = 0; i < sizeof cs_only / sizeof cs_only[0]; i++) {
        const double x = v->real[cs_only[i].slot];
        if (x == 0.0) continue;
        char text[300];
        snprintf(text, sizeof text, "fmi2ExitInitializationMode: %s = %.17g%s, but the pick-off readings and the "
                 "random drift are Co-Simulation only; Model Exchange takes %s = 0 (k_meas = k)",
                 cs_only[i].name, x, cs_only[i].unit, cs_only[i].name);
        env->log(env, MODEL_LOG_ERROR, text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

void ngdrift_noise_me_outputs(ModelValues *v, const double k[3]) { write_reading(v, k); }
