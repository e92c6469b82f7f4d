/*
 * Self-checking harness of the coupled NGSystem FMU (NGDrift and NGCompensator as
 * parts of one binary), linked directly with its staged sources. Built by
 * tests/test_c_harness.py plain (-O2), under AddressSanitizer +
 * UndefinedBehaviorSanitizer, and under ThreadSanitizer (group "threads").
 *
 * What it checks that only a composite FMU has: the parts' parameters reach the parts
 * and their bounds are enforced under the system's names; inside each fmi2DoStep the
 * compensator sees the gyro's axis of the same instant (its residual is the angle
 * between the two axes the FMU reports, recomputed here); a failing part names
 * itself; nothing is logged at Warning or worse over a 3-day run; FMU states (in
 * memory and serialized) and fmi2Reset restore both parts bit for bit; instances in
 * parallel threads give the sequential bits.
 *
 * Usage: test_fmi2_ngsystem [GROUP...]   (no argument: every group)
 * Prints one line per check and finally "N passed, M failed"; exits 1 on a failure.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

#define HOUR 3600.0
#define DAY 86400.0

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif

static int n_passed, n_failed;

static int check(int ok, const char *format, ...) PRINTF_LIKE(2, 3);

static int check(int ok, const char *format, ...) {
    va_list args;
    va_start(args, format);
    printf("%s ", ok ? "ok  " : "FAIL");
    vprintf(format, args);
    printf("\n");
    va_end(args);
    fflush(stdout);
    if (ok)
        n_passed++;
    else
        n_failed++;
    return ok;
}

/* ---- the importer side -------------------------------------------------------- */

typedef struct {
    char message[4096];
    fmi2Status status, worst;
    long count;
} Env;

static void logger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    Env *env = (Env *)environment;
    va_list args;
    (void)instanceName, (void)category;
    if (!env) return;
    va_start(args, message);
    vsnprintf(env->message, sizeof env->message, message, args);
    va_end(args);
    env->status = status;
    if (status > env->worst) env->worst = status;
    env->count++;
}

static fmi2Component instantiate(Env *env, const char *name, fmi2Boolean logging_on) {
    memset(env, 0, sizeof *env);
    const fmi2CallbackFunctions functions = {logger, calloc, free, NULL, env};
    return fmi2Instantiate(name, fmi2CoSimulation, MODEL_GUID, "", &functions, fmi2False, logging_on);
}

/* ---- a scenario: unequal, mixed-sign coefficients, miscalibrated estimates ----- */

#define N_PARAMS 14
static const fmi2ValueReference PARAM_VR[N_PARAMS] = {
    VR_NGDrift_m11,       VR_NGDrift_m12,       VR_NGDrift_m21,       VR_NGDrift_m22,
    VR_NGDrift_latitude,  VR_NGDrift_rho0,      VR_NGDrift_sigma0,    VR_NGCompensator_m11,
    VR_NGCompensator_m12, VR_NGCompensator_m21, VR_NGCompensator_m22, VR_NGCompensator_latitude,
    VR_NGCompensator_rho0, VR_NGCompensator_sigma0};

static void scenario(double v[N_PARAMS], double scale) {
    const double gyro[4] = {0.012, -0.007, 0.004, -0.009}, estimate[4] = {0.011, -0.0075, 0.0045, -0.0085};
    for (int i = 0; i < 4; i++) v[i] = scale * gyro[i], v[7 + i] = scale * estimate[i];
    v[4] = v[11] = -0.5759586531581288; /* -33 deg */
    v[5] = v[12] = 1.2217304763960306;  /* 70 deg */
    v[6] = v[13] = -0.6981317007977318; /* -40 deg */
}

#define N_OUT 9
static const fmi2ValueReference OUT_VR[N_OUT] = {
    VR_NGDrift_k_x,          VR_NGDrift_k_y,          VR_NGDrift_k_z,
    VR_NGCompensator_k_hat_x, VR_NGCompensator_k_hat_y, VR_NGCompensator_k_hat_z,
    VR_NGCompensator_residual, VR_NGDrift_drift_angle,  VR_NGCompensator_sigma_hat};

static int start(fmi2Component c, const double v[N_PARAMS], int method) {
    const fmi2ValueReference method_vr = VR_NGCompensator_method;
    return fmi2SetReal(c, PARAM_VR, N_PARAMS, v) == fmi2OK && fmi2SetInteger(c, &method_vr, 1, &method) == fmi2OK &&
           fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK &&
           fmi2EnterInitializationMode(c) == fmi2OK && fmi2ExitInitializationMode(c) == fmi2OK;
}

/* Steps of `h` from time `t` to `t + n h`, keeping the outputs after each; 1 if all OK. */
static int steps(fmi2Component c, double t, double h, int n, double (*out)[N_OUT]) {
    for (int i = 0; i < n; i++) {
        if (fmi2DoStep(c, t + i * h, h, fmi2True) != fmi2OK) return 0;
        if (out && fmi2GetReal(c, OUT_VR, N_OUT, out[i]) != fmi2OK) return 0;
    }
    return 1;
}

static int same_bits(const void *a, const void *b, int n) {
    return memcmp(a, b, (size_t)n * N_OUT * sizeof(double)) == 0;
}

/* The angle between two vectors, atan2(|a x b|, a . b): an independent formula. */
static double angle(const double a[3], const double b[3]) {
    const double cx = a[1] * b[2] - a[2] * b[1], cy = a[2] * b[0] - a[0] * b[2], cz = a[0] * b[1] - a[1] * b[0];
    return atan2(sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

#define N_RUN 72 /* 3 days of hourly steps */

/* ---- groups ------------------------------------------------------------------- */

static void group_parameters(void) {
    Env env;
    fmi2Component c = instantiate(&env, "parameters", fmi2False);
    check(c != NULL, "instantiate");
    if (!c) return;
    const fmi2ValueReference rho0 = VR_NGCompensator_rho0, method = VR_NGCompensator_method;
    const double bad_rho0 = 4.0;
    const int bad_method = 5;
    fmi2Status s = fmi2SetReal(c, &rho0, 1, &bad_rho0);
    check(s == fmi2Error && strstr(env.message, "NGCompensator.rho0 = 4 rad is out of range") &&
              strstr(env.message, "valid range [0, 3.14159265358979"),
          "NGCompensator.rho0 = 4 refused naming it and its range: \"%s\"", env.message);
    fmi2Reset(c);
    s = fmi2SetInteger(c, &method, 1, &bad_method);
    check(s == fmi2Error && strstr(env.message, "NGCompensator.method = 5 is out of range; valid range [0, 4]"),
          "NGCompensator.method = 5 refused: \"%s\"", env.message);
    fmi2Reset(c);
    double v[N_PARAMS], got[N_PARAMS];
    scenario(v, 1.0);
    check(start(c, v, COMPENSATIONMETHOD_FIRST), "a run starts");
    check(fmi2GetReal(c, PARAM_VR, N_PARAMS, got) == fmi2OK && memcmp(v, got, sizeof v) == 0,
          "every part parameter reads back as set");
    const fmi2ValueReference regime = VR_NGCompensator_regime;
    int r = -1;
    const fmi2Status got_regime = fmi2GetInteger(c, &regime, 1, &r);
    check(got_regime == fmi2OK && r >= 0 && r <= 4, "NGCompensator.regime = %d", r);
    fmi2FreeInstance(c);
}

static void group_coupling(void) {
    static double out[N_RUN][N_OUT];
    for (int method = COMPENSATIONMETHOD_NONE; method <= COMPENSATIONMETHOD_NUMERICAL; method++) {
        Env env;
        fmi2Component c = instantiate(&env, "coupling", fmi2True);
        fmi2SetDebugLogging(c, fmi2True, 0, NULL);
        double v[N_PARAMS];
        scenario(v, 1.0);
        const int ok = start(c, v, method) && steps(c, 0.0, HOUR, N_RUN, out);
        check(ok, "method %d: 3 days of hourly steps", method);
        double worst = 0.0, norm = 0.0;
        for (int i = 0; ok && i < N_RUN; i++) {
            const double d = fabs(out[i][6] - angle(out[i], out[i] + 3));
            worst = d > worst ? d : worst;
            const double n = fabs(sqrt(out[i][0] * out[i][0] + out[i][1] * out[i][1] + out[i][2] * out[i][2]) - 1);
            norm = n > norm ? n : norm;
        }
        check(ok && worst <= 1e-13, "method %d: the residual is the angle between the k and k_hat of the same "
              "instant (worst difference %.3g rad)", method, worst);
        check(ok && norm <= 1e-14, "method %d: |k| = 1 (worst %.3g)", method, norm);
        check(ok && out[N_RUN - 1][7] > 0.01, "method %d: the gyro drifted %.4f rad", method, out[N_RUN - 1][7]);
        check(env.count > N_RUN && env.worst == fmi2OK,
              "method %d: %ld messages logged, all categories on, none of Warning or worse (worst %d)", method,
              env.count, (int)env.worst);
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
}

static void group_failure(void) {
    Env env;
    fmi2Component c = instantiate(&env, "failure", fmi2False);
    double v[N_PARAMS];
    scenario(v, 1.0);
    check(start(c, v, COMPENSATIONMETHOD_SECOND), "a run starts");
    const fmi2Status s = fmi2DoStep(c, 0.0, 1e300, fmi2True);
    check(s == fmi2Error && strncmp(env.message, "NGDrift: fmi2DoStep", 19) == 0,
          "a step of 1e300 s fails in the gyro, which names itself: \"%s\"", env.message);
    check(fmi2DoStep(c, 0.0, HOUR, fmi2True) == fmi2Error, "after the failure, steps are refused");
    check(fmi2Reset(c) == fmi2OK && start(c, v, COMPENSATIONMETHOD_SECOND) && steps(c, 0.0, HOUR, 2, NULL),
          "fmi2Reset brings the instance back");
    fmi2FreeInstance(c);
}

static void group_state(void) {
    static double ahead[24][N_OUT], again[24][N_OUT], elsewhere[24][N_OUT], reset[48][N_OUT], first[48][N_OUT];
    Env env, other_env;
    fmi2Component c = instantiate(&env, "state", fmi2False);
    fmi2Component other = instantiate(&other_env, "other", fmi2False);
    double v[N_PARAMS];
    scenario(v, 1.0);
    check(start(c, v, COMPENSATIONMETHOD_NUMERICAL) && steps(c, 0.0, HOUR, 24, first), "day 1");
    fmi2FMUstate saved = NULL, restored = NULL;
    size_t size = 0;
    const int got = fmi2GetFMUstate(c, &saved) == fmi2OK && fmi2SerializedFMUstateSize(c, saved, &size) == fmi2OK;
    check(got && size > 0, "state at day 1: %zu serialized bytes", size);
    fmi2Byte *bytes = (fmi2Byte *)malloc(size);
    check(bytes && fmi2SerializeFMUstate(c, saved, bytes, size) == fmi2OK, "serialized");
    check(steps(c, DAY, HOUR, 24, ahead), "day 2");
    memcpy(first + 24, ahead, sizeof ahead);
    check(fmi2SetFMUstate(c, saved) == fmi2OK && steps(c, DAY, HOUR, 24, again) && same_bits(again, ahead, 24),
          "day 2 again from the state: the same bits");
    check(fmi2DeSerializeFMUstate(other, bytes, size, &restored) == fmi2OK &&
              fmi2SetFMUstate(other, restored) == fmi2OK && steps(other, DAY, HOUR, 24, elsewhere) &&
              same_bits(elsewhere, ahead, 24),
          "day 2 in another instance from the bytes: the same bits");
    bytes[size / 2] ^= 1;
    fmi2FMUstate damaged = NULL;
    check(fmi2DeSerializeFMUstate(other, bytes, size, &damaged) == fmi2Error &&
              strstr(other_env.message, "damaged"),
          "damaged bytes refused: \"%s\"", other_env.message);
    check(fmi2Reset(c) == fmi2OK && start(c, v, COMPENSATIONMETHOD_NUMERICAL) && steps(c, 0.0, HOUR, 48, reset) &&
              same_bits(reset, first, 48),
          "after fmi2Reset, the same run gives the same bits");
    fmi2FreeFMUstate(c, &saved);
    fmi2FreeFMUstate(other, &restored);
    free(bytes);
    fmi2FreeInstance(c);
    fmi2FreeInstance(other);
}

#define N_THREADS 4

typedef struct {
    double scale;
    int ok;
    double out[N_RUN][N_OUT];
} Job;

static void run_job(Job *job) {
    Env env;
    fmi2Component c = instantiate(&env, "job", fmi2False);
    double v[N_PARAMS];
    scenario(v, job->scale);
    job->ok = c && start(c, v, COMPENSATIONMETHOD_SECOND) && steps(c, 0.0, HOUR, N_RUN, job->out);
    if (c) fmi2FreeInstance(c);
}

static void *job_main(void *arg) {
    run_job((Job *)arg);
    return NULL;
}

static void group_threads(void) {
    static Job parallel[N_THREADS], sequential[N_THREADS];
    pthread_t threads[N_THREADS];
    int started[N_THREADS];
    for (int i = 0; i < N_THREADS; i++) {
        parallel[i].scale = sequential[i].scale = 1.0 + 0.25 * i;
        run_job(&sequential[i]);
    }
    for (int i = 0; i < N_THREADS; i++) started[i] = pthread_create(&threads[i], NULL, job_main, &parallel[i]) == 0;
    for (int i = 0; i < N_THREADS; i++)
        if (started[i]) pthread_join(threads[i], NULL);
    for (int i = 0; i < N_THREADS; i++)
        check(started[i] && parallel[i].ok && sequential[i].ok &&
                  same_bits(parallel[i].out, sequential[i].out, N_RUN),
              "thread %d: 3 days, the bits of the sequential run", i);
}

static const struct {
    const char *name;
    void (*run)(void);
} GROUPS[] = {{"parameters", group_parameters}, {"coupling", group_coupling}, {"failure", group_failure},
              {"state", group_state},           {"threads", group_threads}};

int main(int argc, char **argv) {
    const int n_groups = (int)(sizeof GROUPS / sizeof GROUPS[0]);
    for (int a = 1; a < argc; a++) {
        int known = 0;
        for (int k = 0; k < n_groups; k++) known += strcmp(argv[a], GROUPS[k].name) == 0;
        if (!known) {
            fprintf(stderr, "unknown group %s; groups:", argv[a]);
            for (int k = 0; k < n_groups; k++) fprintf(stderr, " %s", GROUPS[k].name);
            fprintf(stderr, "\n");
            return 2;
        }
    }
    for (int k = 0; k < n_groups; k++) {
        int selected = argc == 1;
        for (int a = 1; a < argc; a++) selected = selected || strcmp(argv[a], GROUPS[k].name) == 0;
        if (!selected) continue;
        printf("# %s\n", GROUPS[k].name);
        GROUPS[k].run();
    }
    printf("%d passed, %d failed\n", n_passed, n_failed);
    return n_failed ? 1 : 0;
}
