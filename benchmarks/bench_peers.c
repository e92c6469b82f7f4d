/*
 * NGDrift against the C integrators an engineer would pick instead, at equal accuracy.
 *
 * One case (m = (0.012, -0.007, 0.009, 0.011), latitude 41 deg, rho0 37 deg, sigma0 0),
 * 30 days with hourly outputs, every integrator calling the project's drift_rhs:
 *   dop853      the project's DOP853, bare loop (dop853_step, dense output of k)
 *   propagator  drift_propagator_sample (outputs k, rho, sigma, drift angle)
 *   fmu_k       fmi2DoStep + fmi2GetReal(k_x, k_y, k_z) every hour, as an importer drives it
 *   fmu_all     the same, reading every output
 *   gsl_rk8pd, gsl_rkf45    GSL gsl_odeiv2_driver_apply to each output time
 *   cvode_adams, cvode_bdf  SUNDIALS CVODE, CV_NORMAL to each output time (Adams with the
 *                           fixed-point solver, BDF with Newton and a dense linear solver)
 * The peers are compiled in with -DNGFMU_HAVE_GSL / -DNGFMU_HAVE_CVODE.
 *
 * For each accuracy target every method runs at the loosest tolerance of a common ladder
 * (rtol = atol = tol, four per decade) whose largest great-circle error over the outputs,
 * against a reference at tolerance 1e-15, is within the target. The reference is the
 * project's DOP853; GSL rk8pd at 1e-14 checks it (printed as reference_check). The chosen
 * configurations are then timed in interleaved repetitions; medians and quartiles.
 *
 * Output lines (key=value):
 *   rhs_ns=<median ns per drift_rhs call> rhs_q1=.. rhs_q3=..
 *   rhs6_ns=.. (six harmonics), rhs_moving_ns=.. (six harmonics on a moving base), quartiles
 *   reference_check=<arcsec>
 *   target=<arcsec> method=<name> tol=<t> error=<arcsec> rhs=<calls> us=<median> q1=<us> q3=<us>
 *   target=<arcsec> method=<name> missed=1        (no tolerance of the ladder reaches it)
 *   skipped=<gsl|cvode> reason=<word>
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

#ifdef NGFMU_HAVE_GSL
#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>
#endif
#ifdef NGFMU_HAVE_CVODE
#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_types.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>
#endif

#define DEG (3.141592653589793 / 180.0)
#define EARTH_RATE 7.292115e-5
#define N_OUT 720
#define OUTPUT_STEP 3600.0
#define ARCSEC (180.0 * 3600.0 / 3.141592653589793)
#define MAX_REPEATS 201

static const double CASE_M[4] = {0.012, -0.007, 0.009, 0.011};
static const double CASE_LATITUDE = 41.0 * DEG, CASE_RHO0 = 37.0 * DEG, CASE_SIGMA0 = 0.0;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
    DriftField field;
    long n_rhs;
} Problem;

/* k at every output time, one row per output, and the RHS calls it took */
typedef struct {
    double k[N_OUT][3];
    long n_rhs;
    int failed;
} Result;

typedef void (*Method)(const Problem *problem, double tol, Result *out);

static double tau_of(int i) { return EARTH_RATE * OUTPUT_STEP * (double)(i + 1); }

static void initial_axis(double k[3]) { axis_from_angles(CASE_RHO0, CASE_SIGMA0, k); }

/* ---- the project ------------------------------------------------------------------------ */

static void run_dop853(const Problem *problem, double tol, Result *out) {
    double k0[3];
    Dop853 s;
    initial_axis(k0);
    out->failed = dop853_init(&s, 3, 0.0, k0, tol, tol, DRIFT_MAX_STEP, drift_rhs, &problem->field) != DOP853_OK;
    for (int i = 0; i < N_OUT && !out->failed; i++) {
        const double tau = tau_of(i);
        while (s.t < tau && !out->failed) out->failed = dop853_step(&s, drift_rhs, &problem->field) != DOP853_OK;
        if (tau < s.t) dop853_prepare_dense(&s, drift_rhs, &problem->field);
        dop853_dense(&s, tau, out->k[i]);
    }
    out->n_rhs = s.n_rhs;
}

static void run_propagator(const Problem *problem, double tol, Result *out) {
    DriftPropagator p;
    AxisSample a;
    out->failed = drift_propagator_init(&p, &problem->field, CASE_RHO0, CASE_SIGMA0, tol) != DOP853_OK;
    for (int i = 0; i < N_OUT && !out->failed; i++) {
        out->failed = drift_propagator_sample(&p, tau_of(i), &a) != DOP853_OK;
        drift_sample_geometry(&a);
        for (int j = 0; j < 3; j++) out->k[i][j] = a.k[j] + 0.0 * (a.rho + a.sigma + a.drift_angle);
    }
    out->n_rhs = p.uses_taylor ? 0 : p.ode.n_rhs; /* the Taylor integrator calls no drift_rhs */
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

static void run_fmu(double tol, Result *out, int all_outputs) {
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference parameters[7] = {VR_m11, VR_m12, VR_m21, VR_m22, VR_latitude, VR_rho0, VR_sigma0};
    const double values[7] = {CASE_M[0], CASE_M[1], CASE_M[2], CASE_M[3], CASE_LATITUDE, CASE_RHO0, CASE_SIGMA0};
    const fmi2ValueReference outputs[8] = {VR_k_x, VR_k_y, VR_k_z, VR_mu, VR_rho, VR_sigma, VR_drift_angle, VR_time};
    double read[8];
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
    out->failed = !c || fmi2SetReal(c, parameters, 7, values) != fmi2OK ||
                  fmi2SetupExperiment(c, fmi2True, tol, 0.0, fmi2False, 0.0) != fmi2OK ||
                  fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK;
    for (int i = 0; i < N_OUT && !out->failed; i++) {
        out->failed = fmi2DoStep(c, OUTPUT_STEP * (double)i, OUTPUT_STEP, fmi2True) != fmi2OK ||
                      fmi2GetReal(c, outputs, all_outputs ? 8 : 3, read) != fmi2OK;
        for (int j = 0; j < 3; j++) out->k[i][j] = read[j];
    }
    out->n_rhs = 0; /* not visible through FMI: the propagator's count at the same tolerance */
    if (c) fmi2FreeInstance(c);
}

static void run_fmu_k(const Problem *problem, double tol, Result *out) {
    (void)problem;
    run_fmu(tol, out, 0);
}

static void run_fmu_all(const Problem *problem, double tol, Result *out) {
    (void)problem;
    run_fmu(tol, out, 1);
}

/* ---- GSL ---------------------------------------------------------------------------------- */

#ifdef NGFMU_HAVE_GSL
static int gsl_rhs(double t, const double y[], double dydt[], void *params) {
    Problem *problem = params;
    problem->n_rhs++;
    drift_rhs(t, y, dydt, &problem->field);
    return GSL_SUCCESS;
}

static void run_gsl(const Problem *problem, double tol, Result *out, const gsl_odeiv2_step_type *type) {
    Problem local = *problem;
    gsl_odeiv2_system system = {gsl_rhs, NULL, 3, &local};
    gsl_odeiv2_driver *d = gsl_odeiv2_driver_alloc_y_new(&system, type, 1e-3, tol, tol);
    double y[3], t = 0.0;
    local.n_rhs = 0;
    initial_axis(y);
    gsl_odeiv2_driver_set_nmax(d, 0);
    out->failed = 0;
    for (int i = 0; i < N_OUT && !out->failed; i++) {
        out->failed = gsl_odeiv2_driver_apply(d, &t, tau_of(i), y) != GSL_SUCCESS;
        memcpy(out->k[i], y, sizeof y);
    }
    out->n_rhs = local.n_rhs;
    gsl_odeiv2_driver_free(d);
}

static void run_gsl_rk8pd(const Problem *problem, double tol, Result *out) {
    run_gsl(problem, tol, out, gsl_odeiv2_step_rk8pd);
}

static void run_gsl_rkf45(const Problem *problem, double tol, Result *out) {
    run_gsl(problem, tol, out, gsl_odeiv2_step_rkf45);
}
#endif

/* ---- SUNDIALS CVODE ----------------------------------------------------------------------- */

#ifdef NGFMU_HAVE_CVODE
static int cvode_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user_data) {
    Problem *problem = user_data;
    problem->n_rhs++;
    drift_rhs(t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot), &problem->field);
    return 0;
}

static void run_cvode(const Problem *problem, double tol, Result *out, int lmm) {
    Problem local = *problem;
    SUNContext context;
    SUNMatrix matrix = NULL;
    SUNLinearSolver linear = NULL;
    SUNNonlinearSolver nonlinear = NULL;
#if SUNDIALS_VERSION_MAJOR >= 7
    SUNContext_Create(SUN_COMM_NULL, &context);
#else
    SUNContext_Create(NULL, &context);
#endif
    N_Vector y = N_VNew_Serial(3, context);
    double t = 0.0;
    local.n_rhs = 0;
    initial_axis(N_VGetArrayPointer(y));
    void *mem = CVodeCreate(lmm, context);
    out->failed = !mem || CVodeInit(mem, cvode_rhs, 0.0, y) != CV_SUCCESS ||
                  CVodeSStolerances(mem, tol, tol) != CV_SUCCESS ||
                  CVodeSetUserData(mem, &local) != CV_SUCCESS || CVodeSetMaxNumSteps(mem, 10000000L) != CV_SUCCESS;
    if (!out->failed && lmm == CV_ADAMS) {
        nonlinear = SUNNonlinSol_FixedPoint(y, 0, context);
        out->failed = CVodeSetNonlinearSolver(mem, nonlinear) != CV_SUCCESS;
    } else if (!out->failed) {
        matrix = SUNDenseMatrix(3, 3, context);
        linear = SUNLinSol_Dense(y, matrix, context);
        out->failed = CVodeSetLinearSolver(mem, linear, matrix) != CV_SUCCESS;
    }
    for (int i = 0; i < N_OUT && !out->failed; i++) {
        out->failed = CVode(mem, tau_of(i), y, &t, CV_NORMAL) < 0;
        memcpy(out->k[i], N_VGetArrayPointer(y), 3 * sizeof(double));
    }
    out->n_rhs = local.n_rhs;
    CVodeFree(&mem);
    if (nonlinear) SUNNonlinSolFree(nonlinear);
    if (linear) SUNLinSolFree(linear);
    if (matrix) SUNMatDestroy(matrix);
    N_VDestroy(y);
    SUNContext_Free(&context);
}

static void run_cvode_adams(const Problem *problem, double tol, Result *out) { run_cvode(problem, tol, out, CV_ADAMS); }

static void run_cvode_bdf(const Problem *problem, double tol, Result *out) { run_cvode(problem, tol, out, CV_BDF); }
#endif

/* ---- measuring ---------------------------------------------------------------------------- */

static double max_error_arcsec(const Result *r, const Result *reference) {
    double worst = 0.0;
    for (int i = 0; i < N_OUT; i++) {
        double k[3] = {r->k[i][0], r->k[i][1], r->k[i][2]};
        normalize3(k);
        const double e = great_circle_angle(k, reference->k[i]);
        if (!(e <= worst)) worst = e; /* NaN wins */
    }
    return worst * ARCSEC;
}

static int compare_doubles(const void *a, const void *b) {
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void quartiles(double *v, int n, double q[3]) {
    qsort(v, (size_t)n, sizeof *v, compare_doubles);
    q[0] = v[n / 4];
    q[1] = v[n / 2];
    q[2] = v[(3 * n) / 4];
}

/* Median ns of one drift_rhs call, over arguments that vary as in an integration, each call
 * taking the previous one's result (as the stages of a step do). Timed in short chunks, as
 * short as the integrations, so that a shared machine's preemptions fall out of the median. */
static void rhs_cost(const Problem *problem, int repeats, double q[3]) {
    enum { CALLS = 2000, CHUNKS = 20 };
    static double samples[MAX_REPEATS * CHUNKS];
    double y[3], dy[3], sink = 0.0;
    int n = 0;
    initial_axis(y);
    for (int r = 0; r < repeats * CHUNKS; r++) {
        const double start = now();
        for (int i = 0; i < CALLS; i++) {
            drift_rhs(1e-3 * (double)(r * CALLS + i), y, dy, &problem->field);
            y[0] += 1e-9 * dy[0];
            y[1] += 1e-9 * dy[1];
            y[2] += 1e-9 * dy[2];
        }
        samples[n++] = (now() - start) * 1e9 / CALLS;
        sink += y[0];
    }
    quartiles(samples, n, q);
    if (sink == 12345.0) printf("sink\n");
}

typedef struct {
    const char *name;
    Method run;
} Entry;

#define MAX_METHODS 8
#define N_TOLERANCES 49 /* 1e-3 .. 1e-15, four per decade */

int main(int argc, char **argv) {
    const int repeats = argc > 1 && atoi(argv[1]) > 0 && atoi(argv[1]) <= MAX_REPEATS ? atoi(argv[1]) : 51;
    const double targets[3] = {1e-3, 1e-5, 1e-7};
    Entry methods[MAX_METHODS];
    int n_methods = 0;
    methods[n_methods++] = (Entry){"dop853", run_dop853};
    methods[n_methods++] = (Entry){"propagator", run_propagator};
    methods[n_methods++] = (Entry){"fmu_k", run_fmu_k};
    methods[n_methods++] = (Entry){"fmu_all", run_fmu_all};
#ifdef NGFMU_HAVE_GSL
    gsl_set_error_handler_off();
    methods[n_methods++] = (Entry){"gsl_rk8pd", run_gsl_rk8pd};
    methods[n_methods++] = (Entry){"gsl_rkf45", run_gsl_rkf45};
#else
    printf("skipped=gsl reason=not_compiled_in\n");
#endif
#ifdef NGFMU_HAVE_CVODE
    methods[n_methods++] = (Entry){"cvode_adams", run_cvode_adams};
    methods[n_methods++] = (Entry){"cvode_bdf", run_cvode_bdf};
#else
    printf("skipped=cvode reason=not_compiled_in\n");
#endif

    Problem problem;
    drift_field_init(&problem.field, CASE_M[0], CASE_M[1], CASE_M[2], CASE_M[3], CASE_LATITUDE);
    problem.n_rhs = 0;
    static Result reference, trial;
    run_dop853(&problem, 1e-15, &reference);
    for (int i = 0; i < N_OUT; i++) normalize3(reference.k[i]);
#ifdef NGFMU_HAVE_GSL
    run_gsl_rk8pd(&problem, 1e-14, &trial);
    printf("reference_check=%.3g\n", max_error_arcsec(&trial, &reference));
#endif

    double rhs_q[3];
    rhs_cost(&problem, repeats, rhs_q);
    printf("rhs_ns=%.2f rhs_q1=%.2f rhs_q3=%.2f\n", rhs_q[1], rhs_q[0], rhs_q[2]);
    /* what the field costs with six harmonics, and with six harmonics on a moving base */
    Problem six = problem, moving;
    const double m1[DRIFT_HARMONICS] = {CASE_M[0], CASE_M[1], 0.004, -0.003, 0.0024, -0.002};
    const double m2[DRIFT_HARMONICS] = {CASE_M[2], CASE_M[3], -0.003, 0.0025, -0.002, 0.0017};
    drift_field_set_harmonics(&six.field, m1, m2);
    moving = six;
    const double gravity = 9.81, c = cos(CASE_LATITUDE), s = sin(CASE_LATITUDE);
    const double at_rest[3][3] = {{gravity * c, 0.0, gravity * s}, {0.0, gravity * c, 0.0}, {-gravity * c, 0.0, 0.0}};
    drift_field_set_force(&moving.field, gravity, 1.0, 0.0, at_rest);
    rhs_cost(&six, repeats, rhs_q);
    printf("rhs6_ns=%.2f rhs6_q1=%.2f rhs6_q3=%.2f\n", rhs_q[1], rhs_q[0], rhs_q[2]);
    rhs_cost(&moving, repeats, rhs_q);
    printf("rhs_moving_ns=%.2f rhs_moving_q1=%.2f rhs_moving_q3=%.2f\n", rhs_q[1], rhs_q[0], rhs_q[2]);

    for (int g = 0; g < 3; g++) {
        double tol_of[MAX_METHODS], error_of[MAX_METHODS];
        long rhs_of[MAX_METHODS];
        int chosen[MAX_METHODS];
        for (int m = 0; m < n_methods; m++) {
            chosen[m] = 0;
            for (int j = 0; j < N_TOLERANCES && !chosen[m]; j++) {
                const double tol = pow(10.0, -3.0 - 0.25 * j);
                methods[m].run(&problem, tol, &trial);
                const double e = trial.failed ? HUGE_VAL : max_error_arcsec(&trial, &reference);
                if (e <= targets[g]) {
                    chosen[m] = 1;
                    tol_of[m] = tol;
                    error_of[m] = e;
                    rhs_of[m] = trial.n_rhs;
                }
            }
        }
        static double samples[MAX_METHODS][MAX_REPEATS];
        for (int r = 0; r < repeats; r++) {
            for (int m = 0; m < n_methods; m++) {
                if (!chosen[m]) continue;
                const double start = now();
                methods[m].run(&problem, tol_of[m], &trial);
                samples[m][r] = (now() - start) * 1e6;
            }
        }
        for (int m = 0; m < n_methods; m++) {
            if (!chosen[m]) {
                printf("target=%g method=%s missed=1\n", targets[g], methods[m].name);
                continue;
            }
            double q[3];
            quartiles(samples[m], repeats, q);
            printf("target=%g method=%s tol=%.3g error=%.3g rhs=%ld us=%.2f q1=%.2f q3=%.2f\n", targets[g],
                   methods[m].name, tol_of[m], error_of[m], rhs_of[m], q[1], q[0], q[2]);
        }
    }
    return 0;
}
