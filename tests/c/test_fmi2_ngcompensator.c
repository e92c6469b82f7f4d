/*
 * C harness of NGCompensator's input derivatives, linked directly with its staged sources
 * (tests/test_c_harness.py builds it plain and under AddressSanitizer +
 * UndefinedBehaviorSanitizer): method numerical on a moving base stepped at 60 s with f and
 * its first and second derivatives set at every communication point; derivatives that hold
 * for one step only; an FMU state (and its serialization) taken with derivatives pending;
 * two instances interleaved; the methods and the base that do not use the derivatives of f;
 * and the refusals of fmi2SetRealInputDerivatives (a non-input, an unknown value reference,
 * order 0 or above 2, a non-finite value, NULL arrays, the wrong state).
 *
 * Prints one line per failed check and finally "N passed, M failed"; exits 1 on a failure.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

static int n_passed, n_failed;
static char last_message[1024];

static void check(int ok, const char *what) {
    if (ok) {
        n_passed++;
    } else {
        n_failed++;
        printf("FAIL %s (last message: %s)\n", what, last_message);
    }
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env, (void)name, (void)status, (void)category;
    va_list args;
    va_start(args, message);
    vsnprintf(last_message, sizeof last_message, message, args);
    va_end(args);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

#define U 7.292115e-5
#define STEP 60.0
static const fmi2ValueReference FORCE[6] = {VR_f_x, VR_f_y, VR_f_z, VR_f_x, VR_f_y, VR_f_z};
static const fmi2Integer ORDERS[6] = {1, 1, 1, 2, 2, 2};
static const fmi2ValueReference HAT[3] = {VR_k_hat_x, VR_k_hat_y, VR_k_hat_z};

/* f of a vehicle at rest at 41 deg with a sway along xi1 (m/s^2), and its derivatives. */
static void force(double t, double f[3], double d[6]) {
    const double cp = cos(0.7156), sp = sin(0.7156), g = 9.802, c = cos(U * t), s = sin(U * t);
    const double a = 0.3, w = 2.0 * 3.14159265358979 / 700.0;
    f[0] = g * cp * c + a * sin(w * t);
    f[1] = g * cp * s;
    f[2] = g * sp;
    d[0] = -g * U * cp * s + a * w * cos(w * t);
    d[1] = g * U * cp * c;
    d[2] = 0.0;
    d[3] = -g * U * U * cp * c - a * w * w * sin(w * t);
    d[4] = -g * U * U * cp * s;
    d[5] = 0.0;
}

static fmi2Component start(int method, int base) {
    fmi2Component c = fmi2Instantiate("compensator", fmi2CoSimulation, MODEL_GUID, "", &CALLBACKS, fmi2False,
                                      fmi2False);
    check(c != NULL, "fmi2Instantiate");
    if (!c) return NULL;
    const fmi2ValueReference ints[2] = {VR_method, VR_base};
    const fmi2Integer values[2] = {method, base};
    const fmi2ValueReference reals[4] = {VR_m11, VR_m12, VR_m21, VR_m22};
    const double m[4] = {0.012, -0.007, 0.009, 0.011};
    double f[3], d[6];
    force(0.0, f, d);
    check(fmi2SetInteger(c, ints, 2, values) == fmi2OK, "set method and base");
    check(fmi2SetReal(c, reals, 4, m) == fmi2OK, "set the coefficients");
    check(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "fmi2SetupExperiment");
    check(fmi2EnterInitializationMode(c) == fmi2OK, "fmi2EnterInitializationMode");
    check(fmi2SetReal(c, FORCE, 3, f) == fmi2OK, "set f in Initialization Mode");
    check(fmi2ExitInitializationMode(c) == fmi2OK, "fmi2ExitInitializationMode");
    return c;
}

/* Steps from t0 to t_end; with derivatives (up to order 2, 0: held) at every point from
 * derivatives_from on. k_hat at t_end in k. */
static void run(fmi2Component c, double t0, double t_end, int order, double derivatives_from, double k[3]) {
    int ok = 1;
    for (double t = t0; t < t_end; t += STEP) {
        double f[3], d[6];
        force(t, f, d);
        ok = ok && fmi2SetReal(c, FORCE, 3, f) == fmi2OK;
        if (order > 0 && t >= derivatives_from)
            ok = ok && fmi2SetRealInputDerivatives(c, FORCE, 3 * (size_t)order, ORDERS, d) == fmi2OK;
        ok = ok && fmi2DoStep(c, t, STEP, fmi2True) == fmi2OK;
    }
    ok = ok && fmi2GetReal(c, HAT, 3, k) == fmi2OK;
    check(ok, "60 s steps with the inputs and their derivatives");
}

static double angle(const double a[3], const double b[3]) {
    const double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    return atan2(sqrt(x * x + y * y + z * z), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

static void test_numerical(void) {
    double held[3], linear[3], quadratic[3], fine[3];
    fmi2Component c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    run(c, 0.0, 43200.0, 0, 0.0, held);
    fmi2FreeInstance(c);
    c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    run(c, 0.0, 43200.0, 1, 0.0, linear);
    fmi2FreeInstance(c);
    c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    run(c, 0.0, 43200.0, 2, 0.0, quadratic);
    fmi2FreeInstance(c);
    /* the sway's 700 s period over 60 s steps: held f is far off, the quadratic close */
    c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    for (double t = 0.0; t < 43200.0; t += 1.0) {
        double f[3], d[6];
        force(t, f, d);
        fmi2SetReal(c, FORCE, 3, f);
        fmi2SetRealInputDerivatives(c, FORCE, 6, ORDERS, d);
        fmi2DoStep(c, t, 1.0, fmi2True);
    }
    fmi2GetReal(c, HAT, 3, fine);
    fmi2FreeInstance(c);
    const double e0 = angle(held, fine), e1 = angle(linear, fine), e2 = angle(quadratic, fine);
    printf("info 12 h at 60 s against 1 s steps: held %.3g, linear %.3g, quadratic %.3g rad\n", e0, e1, e2);
    check(e0 > 1e-8 && e1 < e0 / 3 && e2 < e1 / 3, "derivatives of orders 1 and 2 bring f to the continuous one");
}

static void test_one_step_only(void) {
    double a[3], b[3];
    fmi2Component c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    run(c, 0.0, STEP, 2, 0.0, a);
    run(c, STEP, 3600.0, 0, 0.0, a);
    fmi2FreeInstance(c);
    c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    run(c, 0.0, STEP, 2, 0.0, b);
    const double zero[6] = {0, 0, 0, 0, 0, 0};
    for (double t = STEP; t < 3600.0; t += STEP) {
        double f[3], d[6];
        force(t, f, d);
        fmi2SetReal(c, FORCE, 3, f);
        fmi2SetRealInputDerivatives(c, FORCE, 6, ORDERS, zero);
        fmi2DoStep(c, t, STEP, fmi2True);
    }
    fmi2GetReal(c, HAT, 3, b);
    fmi2FreeInstance(c);
    check(memcmp(a, b, sizeof a) == 0, "derivatives hold for one step: the next holds f (the same bits as zeros)");
}

static void test_state(void) {
    fmi2Component c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    double k[3], straight[3], again[3], other[3];
    run(c, 0.0, 1800.0, 2, 0.0, k);
    double f[3], d[6];
    force(1800.0, f, d);
    fmi2SetReal(c, FORCE, 3, f);
    check(fmi2SetRealInputDerivatives(c, FORCE, 6, ORDERS, d) == fmi2OK, "derivatives before fmi2GetFMUstate");
    fmi2FMUstate state = NULL;
    check(fmi2GetFMUstate(c, &state) == fmi2OK, "fmi2GetFMUstate with derivatives pending");
    size_t size = 0;
    check(fmi2SerializedFMUstateSize(c, state, &size) == fmi2OK && size > 0, "fmi2SerializedFMUstateSize");
    fmi2Byte *bytes = malloc(size);
    check(bytes && fmi2SerializeFMUstate(c, state, bytes, size) == fmi2OK, "fmi2SerializeFMUstate");
    check(fmi2DoStep(c, 1800.0, STEP, fmi2False) == fmi2OK, "the step after the state");
    run(c, 1800.0 + STEP, 7200.0, 2, 0.0, straight);
    check(fmi2SetFMUstate(c, state) == fmi2OK, "fmi2SetFMUstate");
    check(fmi2DoStep(c, 1800.0, STEP, fmi2False) == fmi2OK, "the step after the restored state");
    run(c, 1800.0 + STEP, 7200.0, 2, 0.0, again);
    check(memcmp(straight, again, sizeof again) == 0, "the restored state keeps the pending derivatives");
    fmi2FMUstate restored = NULL;
    check(bytes && fmi2DeSerializeFMUstate(c, bytes, size, &restored) == fmi2OK, "fmi2DeSerializeFMUstate");
    check(fmi2SetFMUstate(c, restored) == fmi2OK, "fmi2SetFMUstate (deserialized)");
    fmi2DoStep(c, 1800.0, STEP, fmi2False);
    run(c, 1800.0 + STEP, 7200.0, 2, 0.0, again);
    check(memcmp(straight, again, sizeof again) == 0, "the deserialized state keeps them too");
    /* a second instance interleaved with the first gives the same bits */
    fmi2Component e = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (e) {
        check(fmi2SetFMUstate(c, state) == fmi2OK, "fmi2SetFMUstate (interleaved)");
        run(e, 0.0, 1800.0, 2, 0.0, other);
        fmi2DoStep(c, 1800.0, STEP, fmi2False);
        fmi2SetReal(e, FORCE, 3, f);
        fmi2SetRealInputDerivatives(e, FORCE, 6, ORDERS, d);
        fmi2DoStep(e, 1800.0, STEP, fmi2False);
        run(c, 1800.0 + STEP, 7200.0, 2, 0.0, again);
        run(e, 1800.0 + STEP, 7200.0, 2, 0.0, other);
        check(memcmp(other, again, sizeof again) == 0, "two instances interleaved: the same bits");
        fmi2FreeInstance(e);
    }
    fmi2FreeFMUstate(c, &state);
    fmi2FreeFMUstate(c, &restored);
    free(bytes);
    fmi2FreeInstance(c);
}

/* The fixed base, and the averaged methods on the move, do not use the derivatives of f:
 * the same bits with and without them. */
static void test_unused(void) {
    static const struct {
        int method, base;
        const char *what;
    } CASES[] = {{COMPENSATIONMETHOD_NUMERICAL, BASE_FIXED, "numerical on the fixed base"},
                 {COMPENSATIONMETHOD_SECOND, BASE_FIXED, "second on the fixed base"},
                 {COMPENSATIONMETHOD_SECOND, BASE_MOVING, "second on the move"},
                 {COMPENSATIONMETHOD_IMPROVED, BASE_MOVING, "improved on the move"}};
    for (size_t i = 0; i < sizeof CASES / sizeof CASES[0]; i++) {
        double with[3], without[3];
        fmi2Component c = start(CASES[i].method, CASES[i].base);
        if (!c) return;
        run(c, 0.0, 7200.0, 2, 0.0, with);
        fmi2FreeInstance(c);
        c = start(CASES[i].method, CASES[i].base);
        if (!c) return;
        run(c, 0.0, 7200.0, 0, 0.0, without);
        fmi2FreeInstance(c);
        char what[160];
        snprintf(what, sizeof what, "%s: the same bits with and without derivatives of f", CASES[i].what);
        check(memcmp(with, without, sizeof with) == 0, what);
    }
}

/* Each refusal on a fresh instance: fmi2Error leaves an instance in the Error state. */
static void refused(const fmi2ValueReference *vr, size_t n, const fmi2Integer *order, const double *value,
                    int terminated, const char *fragment1, const char *fragment2, const char *what) {
    fmi2Component c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    if (terminated) check(fmi2Terminate(c) == fmi2OK, "fmi2Terminate");
    last_message[0] = '\0';
    const fmi2Status status = fmi2SetRealInputDerivatives(c, vr, n, order, value);
    check(status == fmi2Error && strstr(last_message, "fmi2SetRealInputDerivatives") &&
              strstr(last_message, fragment1) && strstr(last_message, fragment2),
          what);
    fmi2FreeInstance(c);
}

static void test_refusals(void) {
    const fmi2ValueReference f_x = VR_f_x, lat = VR_nav_latitude, m11 = VR_m11, hat = VR_k_hat_x;
    const fmi2ValueReference unknown = MODEL_N_VARIABLES + 3;
    const fmi2Integer zero = 0, one = 1, three = 3;
    const double value = 0.5, nan_value = NAN, inf_value = -INFINITY;
    refused(&f_x, 1, &zero, &value, 0, "order = 0", "f_x", "order 0");
    refused(&lat, 1, &three, &value, 0, "order = 3", "[1, 2]", "order 3");
    refused(&m11, 1, &one, &value, 0, "m11", "is not an input", "a parameter");
    refused(&hat, 1, &one, &value, 0, "k_hat_x", "is not an input", "an output");
    refused(&unknown, 1, &one, &value, 0, "unknown value reference", "", "an unknown value reference");
    refused(&f_x, 1, &one, &nan_value, 0, "f_x", "not finite", "NaN");
    refused(&lat, 1, &one, &inf_value, 0, "nav_latitude", "not finite", "-inf");
    refused(&f_x, 1, NULL, &value, 0, "order[] is NULL", "", "order[] NULL");
    refused(&f_x, 1, &one, NULL, 0, "value[] is NULL", "", "value[] NULL");
    refused(&f_x, 1, &one, &value, 1, "illegal call sequence", "Terminated", "after fmi2Terminate");
    fmi2Component c = start(COMPENSATIONMETHOD_NUMERICAL, BASE_MOVING);
    if (!c) return;
    const fmi2ValueReference others[5] = {VR_nav_latitude, VR_nav_longitude, VR_k_meas_x, VR_k_meas_y, VR_k_meas_z};
    const fmi2Integer orders[5] = {1, 2, 1, 1, 2};
    const double values[5] = {1e-7, -3e-12, 1e-5, 0.0, 2e-9};
    check(fmi2SetRealInputDerivatives(c, others, 5, orders, values) == fmi2OK,
          "the position's and the measured axis' derivatives are accepted");
    check(fmi2SetRealInputDerivatives(c, others, 0, NULL, NULL) == fmi2OK, "nvr = 0 is a no-op");
    fmi2FreeInstance(c);
    /* before fmi2ExitInitializationMode too (where fmi2SetReal may be called) */
    c = fmi2Instantiate("compensator", fmi2CoSimulation, MODEL_GUID, "", &CALLBACKS, fmi2False, fmi2False);
    if (!c) return;
    check(fmi2SetRealInputDerivatives(c, &f_x, 1, &one, &value) == fmi2OK, "derivatives when Instantiated");
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    check(fmi2SetRealInputDerivatives(c, &f_x, 1, &one, &value) == fmi2OK, "derivatives in Initialization Mode");
    fmi2FreeInstance(c);
}

int main(void) {
    test_numerical();
    test_one_step_only();
    test_state();
    test_unused();
    test_refusals();
    printf("%d passed, %d failed\n", n_passed, n_failed);
    return n_failed ? 1 : 0;
}
