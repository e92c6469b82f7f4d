/* NGDrift's pick-off readings k_meas and the random drift of its coefficients
 * (calibration.md). Include after fmu_model.h. */
#ifndef NGDRIFT_NOISE_H
#define NGDRIFT_NOISE_H

/* Relations between the noise parameters the variable bounds cannot state; logs and
 * returns MODEL_ERROR naming the parameter. */
ModelStatus ngdrift_noise_check(const ModelValues *v, const char *function, const ModelEnv *env);

/* Reading 0 (of the initial axis k0) into k_meas: the initial outputs. */
void ngdrift_noise_initial_reading(ModelValues *v, const double k0[3]);

/* After drift_propagator_init: the first perturbation of the coefficients and the first
 * update stop (when coefficient_noise > 0), reading 0. */
ModelStatus ngdrift_noise_initialize(ModelState *state, ModelValues *v, const ModelEnv *env);

/* Before the axis is sampled at t_end: the coefficient updates and the latest reading in
 * (the current communication point, t_end] (pickoff_period > 0), each at its instant. */
ModelStatus ngdrift_noise_advance(ModelState *state, ModelValues *v, double t_end, const ModelEnv *env);

/* tau of the next coefficient update (HUGE_VAL without random drift): a moving base's
 * segment stops there too. */
double ngdrift_noise_next_update_tau(const ModelState *state);

/* No pick-off noise, resolution or period and no random drift (the defaults): every
 * reading is the axis at its communication point, and no coefficient changes. */
int ngdrift_noise_quiet(const ModelState *state, const ModelValues *v);

/* ngdrift_noise_at_point when ngdrift_noise_quiet: the reading of the axis k, which is k. */
void ngdrift_noise_quiet_reading(ModelState *state, ModelValues *v, const double k[3]);

/* After the axis a at t_end is known: with pickoff_period 0, the reading of a. */
void ngdrift_noise_at_point(ModelState *state, ModelValues *v, const AxisSample *a);

/* Model Exchange: MODEL_ERROR (logged, naming the parameter) unless the readings are k. */
ModelStatus ngdrift_noise_me_check(const ModelValues *v, const ModelEnv *env);
/* Model Exchange: k_meas = the unit axis k. */
void ngdrift_noise_me_outputs(ModelValues *v, const double k[3]);

#endif
