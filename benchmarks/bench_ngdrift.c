/*
 * Cost of the FMI layer: a 30-day NGDrift run through fmi2DoStep/fmi2GetReal against the
 * bare propagator loop sampling the same times, for several communication steps.
 * Linked with the staged NGDrift sources. Prints one line per step size:
 *   step_s=<h> bare_s=<t> fmi_s=<t> ratio=<fmi/bare> steps=<n> max_diff=<rad>
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env, (void)name, (void)category;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%d] ", (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define DAYS 30.0
#define EARTH_RATE 7.292115e-5

/* The default parameters of the FMU, as the bare loop needs them. */
static void default_field(DriftField *field, double *rho0, double *sigma0) {
    drift_field_init(field, model_variables[VR_m11].start, model_variables[VR_m12].start,
                     model_variables[VR_m21].start, model_variables[VR_m22].start,
                     model_variables[VR_latitude].start);
    *rho0 = model_variables[VR_rho0].start;
    *sigma0 = model_variables[VR_sigma0].start;
}

static double run_bare(double h, long n, double *k_end) {
    DriftField field;
    double rho0, sigma0;
    default_field(&field, &rho0, &sigma0);
    DriftPropagator p;
    drift_propagator_init(&p, &field, rho0, sigma0, 1e-12);
    AxisSample a;
    double sink = 0;
    for (long i = 1; i <= n; i++) {
        drift_propagator_sample(&p, EARTH_RATE * h * (double)i, &a);
        drift_sample_geometry(&a);
        sink += a.k[0] + a.k[1] + a.k[2] + a.rho + a.sigma + a.drift_angle;
    }
    for (int j = 0; j < 3; j++) k_end[j] = a.k[j];
    return sink;
}

static double run_fmi(double h, long n, double *k_end) {
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
    if (!c || fmi2SetupExperiment(c, fmi2True, 1e-12, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) {
        fprintf(stderr, "initialization failed\n");
        exit(1);
    }
    const fmi2ValueReference vrs[7] = {VR_k_x, VR_k_y, VR_k_z, VR_mu, VR_rho, VR_sigma, VR_drift_angle};
    double values[7];
    double sink = 0;
    for (long i = 0; i < n; i++) {
        if (fmi2DoStep(c, h * (double)i, h, fmi2True) != fmi2OK || fmi2GetReal(c, vrs, 7, values) != fmi2OK) {
            fprintf(stderr, "step failed\n");
            exit(1);
        }
        sink += values[0] + values[1] + values[2] + values[4] + values[5] + values[6];
    }
    for (int j = 0; j < 3; j++) k_end[j] = values[j];
    fmi2FreeInstance(c);
    return sink;
}

int main(int argc, char **argv) {
    const int repeats = argc > 1 ? atoi(argv[1]) : 3;
    const double steps[] = {1.0, 60.0, 3600.0};
    for (size_t s = 0; s < sizeof steps / sizeof steps[0]; s++) {
        const double h = steps[s];
        const long n = (long)(DAYS * 86400.0 / h);
        double best_bare = INFINITY, best_fmi = INFINITY, k_bare[3], k_fmi[3], sink = 0;
        for (int r = 0; r < repeats; r++) {
            double t0 = now();
            sink += run_bare(h, n, k_bare);
            double t1 = now();
            sink += run_fmi(h, n, k_fmi);
            double t2 = now();
            if (t1 - t0 < best_bare) best_bare = t1 - t0;
            if (t2 - t1 < best_fmi) best_fmi = t2 - t1;
        }
        printf("step_s=%g bare_s=%.6f fmi_s=%.6f ratio=%.3f steps=%ld max_diff=%.3g sink=%.3g\n", h, best_bare,
               best_fmi, best_fmi / best_bare, n, great_circle_angle(k_bare, k_fmi), sink);
    }
    return 0;
}
