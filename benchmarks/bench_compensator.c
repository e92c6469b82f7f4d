/*
 * Cost of the compensator's prediction methods per output time: hourly output times over
 * 30 days (720 calls, tau = U * 3600 s * i), init excluded; the init cost separately.
 * Best of REPEATS runs (default 5) of each. Methods:
 *   1  first_approximation_axis           (closed-form (3.1))
 *   2  improved_first_approximation_axis  ((3.1)+(3.2)+(3.4))
 *   3  second_approximation_axis          (second-order averaging, DOP853 on the averaged equation)
 *   4  drift_propagator_sample            (DOP853 on the full model)
 * at the default parameters of ngfmu/bench.py (all m = 0.01, latitude 45 deg, rho0 = 50 deg)
 * and the integrator tolerance TOL (default 1e-12, the FMUs' default) for 3 and 4; with
 * HARMONICS = 1 the same with six harmonics (harmonics.md), m_ij = +-0.01/j, mixed signs.
 *
 * Build and run from the repository root:
 *   cc -std=c99 -O2 -I fmu_src/core benchmarks/bench_compensator.c \
 *      fmu_src/core/first_approximation.c fmu_src/core/second_approximation.c \
 *      fmu_src/core/second_order_terms.c fmu_src/core/dop853.c fmu_src/core/drift_field.c \
 *      fmu_src/core/drift_propagator.c fmu_src/core/drift_taylor.c -lm -o /tmp/bench_compensator
 *   /tmp/bench_compensator [REPEATS [TOL [HARMONICS]]]
 * One line per method:
 *   method=<m> ns_per_output=<mean ns per call> init_us=<us per init> outputs=720 max_angle_to_4=<rad>
 * (max_angle_to_4: the largest great-circle angle to method 4 over the outputs, a sanity
 * check that every method computed something sensible; sink: keeps the work observable.)
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "compensation.h"
#include "drift_propagator.h"

#define EARTH_RATE 7.292115e-5
#define N_OUTPUTS 720 /* hourly over 30 days */
#define INIT_REPEATS 200

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static const DriftEstimate CASE = {0.01, 0.01, 0.01, 0.01, 0.7853981633974483, 0.8726646259971648, 0.0, {0}, {0}};
static const DriftEstimate CASE_HARMONICS = {0.01,       -0.005, -0.01, 0.005, 0.7853981633974483, 0.8726646259971648,
                                             0.0,        {-0.01 / 3, 0.01 / 4, 0.01 / 5, -0.01 / 6},
                                             {-0.01 / 3, -0.01 / 4, 0.01 / 5, 0.01 / 6}};

typedef struct {
    DriftEstimate p;
    FirstApproximation fa;
    SecondApproximation sa;
    DriftPropagator dp;
} States;

static void init_method(int method, States *s, double tol) {
    Dop853Status status = DOP853_OK;
    const DriftEstimate *p = &s->p;
    if (method <= 2) {
        first_approximation_init(&s->fa, p);
    } else if (method == 3) {
        status = second_approximation_init(&s->sa, p, tol);
    } else {
        DriftField field;
        double m1[6], m2[6];
        drift_estimate_harmonics(p, m1, m2);
        drift_field_init(&field, p->m11, p->m12, p->m21, p->m22, p->latitude);
        drift_field_set_harmonics(&field, m1, m2);
        status = drift_propagator_init(&s->dp, &field, p->rho0, p->sigma0, tol);
    }
    if (status != DOP853_OK) {
        fprintf(stderr, "method %d: init failed: %s\n", method, dop853_status_message(status));
        exit(1);
    }
}

static void predict(int method, States *s, double tau, double k[3], double *sigma) {
    Dop853Status status = DOP853_OK;
    switch (method) {
    case 1:
        first_approximation_axis(&s->fa, tau, k, sigma);
        break;
    case 2:
        improved_first_approximation_axis(&s->fa, tau, k, sigma);
        break;
    case 3:
        status = second_approximation_axis(&s->sa, tau, k, sigma);
        break;
    default: {
        AxisSample a;
        status = drift_propagator_sample(&s->dp, tau, &a);
        for (int i = 0; i < 3; i++) k[i] = a.k[i];
        *sigma = drift_sample_azimuth(&a); /* as NGCompensator: k and sigma */
    }
    }
    if (status != DOP853_OK) {
        fprintf(stderr, "method %d: prediction at tau = %g failed: %s\n", method, tau, dop853_status_message(status));
        exit(1);
    }
}

int main(int argc, char **argv) {
    const int repeats = argc > 1 ? atoi(argv[1]) : 5;
    const double tol = argc > 2 ? atof(argv[2]) : 1e-12;
    const int harmonics = argc > 3 ? atoi(argv[3]) : 0;
    static double axes[5][N_OUTPUTS][3];
    static States states;
    states.p = harmonics ? CASE_HARMONICS : CASE;
    double tau[N_OUTPUTS];
    for (int i = 0; i < N_OUTPUTS; i++) tau[i] = EARTH_RATE * 3600.0 * (double)(i + 1);
    double sink = 0.0;
    const int order[4] = {4, 1, 2, 3}; /* method 4 first: the others are compared with it */
    for (int m = 0; m < 4; m++) {
        const int method = order[m];
        double best_out = HUGE_VAL, best_init = HUGE_VAL;
        for (int r = 0; r < (repeats > 0 ? repeats : 1); r++) {
            const int n_init = method == 4 ? INIT_REPEATS / 10 : INIT_REPEATS;
            double t0 = now_ns();
            for (int j = 0; j < n_init; j++) {
                init_method(method, &states, tol);
                sink += states.fa.z0 + states.sa.K0[0] + states.dp.ode.h;
            }
            const double t_init = (now_ns() - t0) / n_init;
            init_method(method, &states, tol);
            t0 = now_ns();
            for (int i = 0; i < N_OUTPUTS; i++) {
                double sigma;
                predict(method, &states, tau[i], axes[method][i], &sigma);
                sink += sigma;
            }
            const double t_out = (now_ns() - t0) / N_OUTPUTS;
            if (t_out < best_out) best_out = t_out;
            if (t_init < best_init) best_init = t_init;
        }
        double worst = 0.0;
        for (int i = 0; i < N_OUTPUTS; i++) worst = fmax(worst, great_circle_angle(axes[method][i], axes[4][i]));
        printf("method=%d ns_per_output=%.1f init_us=%.3f outputs=%d max_angle_to_4=%.3g\n", method, best_out,
               1e-3 * best_init, N_OUTPUTS, worst);
    }
    printf("tolerance=%g repeats=%d harmonics=%d sink=%.6g\n", tol, repeats, harmonics, sink);
    return 0;
}
