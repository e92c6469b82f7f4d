/*
 * C harness of NGDrift's Model Exchange interface (FMI 2.0) and of its FMI 3.0 edition
 * (Co-Simulation and Model Exchange), linked directly with the staged sources and both
 * generic layers (fmi2_cosim.c and fmi3.c export different names, so one program holds
 * both and compares them bit for bit). Groups:
 *
 *   me        FMI 2.0 ME: a legal sequence integrated with classical RK4 (30 days,
 *             30 s) against the Co-Simulation run; every illegal call logged and
 *             refused; directional derivatives against central differences; FMU state.
 *   fmi3      FMI 3.0: Co-Simulation and RK4 Model Exchange runs bit-identical to the
 *             FMI 2.0 ones, FMU state save/restore/serialize, illegal calls refused,
 *             NULL instances refused without a crash.
 *
 * Prints one line per check and ends with "N passed, M failed".
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wstrict-prototypes" /* the standard's "()" callbacks */
#endif
#include "fmi3Functions.h"
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
#include "fmu_model.h"

#define HOUR 3600.0
#define DAY 86400.0
#define ARCSEC (3.14159265358979323846 / 648000.0)
#define N_HOURS (30 * 24)
#define RK4_STEP 30.0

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
    if (ok) n_passed++;
    else n_failed++;
    return ok;
}

static int contains(const char *text, const char *part) { return strstr(text, part) != NULL; }

/* ---- logging, both editions -------------------------------------------------------- */

typedef struct {
    char message[4096];
    int status;
    long count;
} Env;

static void logger2(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    Env *env = (Env *)environment;
    va_list args;
    (void)instanceName, (void)category;
    va_start(args, message);
    vsnprintf(env->message, sizeof env->message, message, args);
    va_end(args);
    env->status = (int)status;
    env->count++;
}

static void logger3(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                    fmi3String message) {
    Env *env = (Env *)environment;
    (void)category;
    snprintf(env->message, sizeof env->message, "%s", message);
    env->status = (int)status;
    env->count++;
}

static int refused(int status, const Env *env, const char *what, const char *part) {
    return check(status == 3 && env->status == 3 && contains(env->message, part), "%s -> Error, logged \"%s\"",
                 what, env->message);
}

/* ---- parameters: unequal, mixed-sign coefficients ------------------------------------ */

static const fmi2ValueReference PARAM_VR[] = {VR_m11, VR_m12, VR_m21, VR_m22, VR_latitude, VR_rho0, VR_sigma0};
static const double PARAM_VALUE[] = {0.013, -0.007, 0.011, -0.017, 0.6457718232379019, 1.064650843716541,
                                     -0.4014257279586958};
#define N_PARAMS (sizeof PARAM_VR / sizeof PARAM_VR[0])
static const fmi2ValueReference STATE_VR[3] = {VR_k_x, VR_k_y, VR_k_z};
static const fmi2ValueReference OUT_VR[] = {VR_k_x, VR_k_y, VR_k_z, VR_mu, VR_rho, VR_sigma, VR_drift_angle,
                                            VR_der_k_x, VR_der_k_y, VR_der_k_z};
#define N_OUT (sizeof OUT_VR / sizeof OUT_VR[0])

static double angle(const double a[3], const double b[3]) {
    const double c[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    return atan2(sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

/* ---- FMI 2.0 ------------------------------------------------------------------------- */

static fmi2Component instantiate2(Env *env, fmi2Type type) {
    const fmi2CallbackFunctions functions = {logger2, calloc, free, NULL, env};
    memset(env, 0, sizeof *env);
    return fmi2Instantiate("harness", type, MODEL_GUID, "", &functions, fmi2False, fmi2False);
}

/* Instantiated -> Event Mode (ME) or Step Complete (CS), with the parameters. */
static int start2(fmi2Component c) {
    int ok = fmi2SetupExperiment(c, fmi2True, 1e-12, 0.0, fmi2False, 0.0) == fmi2OK;
    ok = ok && fmi2EnterInitializationMode(c) == fmi2OK;
    ok = ok && fmi2SetReal(c, PARAM_VR, N_PARAMS, PARAM_VALUE) == fmi2OK;
    return ok && fmi2ExitInitializationMode(c) == fmi2OK;
}

static int to_continuous_time2(fmi2Component c) {
    fmi2EventInfo info;
    memset(&info, 0xff, sizeof info);
    int ok = start2(c) && fmi2NewDiscreteStates(c, &info) == fmi2OK;
    ok = ok && !info.newDiscreteStatesNeeded && !info.terminateSimulation && !info.nextEventTimeDefined &&
         !info.valuesOfContinuousStatesChanged && !info.nominalsOfContinuousStatesChanged;
    return ok && fmi2EnterContinuousTimeMode(c) == fmi2OK;
}

typedef int (*Rhs)(void *c, double t, const double x[3], double dx[3]);

static int rhs2(void *c, double t, const double x[3], double dx[3]) {
    return fmi2SetTime(c, t) == fmi2OK && fmi2SetContinuousStates(c, x, 3) == fmi2OK &&
           fmi2GetDerivatives(c, dx, 3) == fmi2OK;
}

static int completed2(void *c) {
    fmi2Boolean enter = fmi2True, terminate = fmi2True;
    return fmi2CompletedIntegratorStep(c, fmi2True, &enter, &terminate) == fmi2OK && !enter && !terminate;
}

/* Classical RK4 from the instance's current state over n steps of h; hourly outputs. */
static int rk4(void *c, Rhs rhs, int (*completed)(void *), double x[3], double hourly[][N_OUT],
               int (*get)(void *, double *)) {
    const int per_hour = (int)(HOUR / RK4_STEP);
    double t = 0.0;
    for (int hour = 0; hour < N_HOURS; hour++) {
        for (int s = 0; s < per_hour; s++) {
            double k1[3], k2[3], k3[3], k4[3], y[3];
            if (!rhs(c, t, x, k1)) return 0;
            for (int i = 0; i < 3; i++) y[i] = x[i] + 0.5 * RK4_STEP * k1[i];
            if (!rhs(c, t + 0.5 * RK4_STEP, y, k2)) return 0;
            for (int i = 0; i < 3; i++) y[i] = x[i] + 0.5 * RK4_STEP * k2[i];
            if (!rhs(c, t + 0.5 * RK4_STEP, y, k3)) return 0;
            for (int i = 0; i < 3; i++) y[i] = x[i] + RK4_STEP * k3[i];
            if (!rhs(c, t + RK4_STEP, y, k4)) return 0;
            for (int i = 0; i < 3; i++) x[i] += RK4_STEP / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
            t = (hour * per_hour + s + 1) * RK4_STEP;
            double unused[3];
            if (!rhs(c, t, x, unused) || !completed(c)) return 0;
        }
        if (!get(c, hourly[hour])) return 0;
    }
    return 1;
}

static int get2(void *c, double *out) { return fmi2GetReal(c, OUT_VR, N_OUT, out) == fmi2OK; }

static int cs_run2(double hourly[][N_OUT]) {
    Env env;
    fmi2Component c = instantiate2(&env, fmi2CoSimulation);
    int ok = c && start2(c);
    for (int hour = 0; ok && hour < N_HOURS; hour++)
        ok = fmi2DoStep(c, hour * HOUR, HOUR, fmi2True) == fmi2OK && get2(c, hourly[hour]);
    fmi2FreeInstance(c);
    return ok;
}

static int me_run2(double hourly[][N_OUT]) {
    Env env;
    fmi2Component c = instantiate2(&env, fmi2ModelExchange);
    double x[3];
    int ok = c && to_continuous_time2(c) && fmi2GetContinuousStates(c, x, 3) == fmi2OK;
    ok = ok && rk4(c, rhs2, completed2, x, hourly, get2);
    fmi2FreeInstance(c);
    return ok;
}

static double cs_hourly[N_HOURS][N_OUT], me_hourly[N_HOURS][N_OUT];
static double cs3_hourly[N_HOURS][N_OUT], me3_hourly[N_HOURS][N_OUT];

static void group_me_sequence(void) {
    Env env;
    fmi2Component c = instantiate2(&env, fmi2ModelExchange);
    check(c != NULL, "fmi2Instantiate(fmi2ModelExchange) of NGDrift gives an instance");
    double nominal[3] = {0, 0, 0};
    check(fmi2GetNominalsOfContinuousStates(c, nominal, 3) == fmi2OK && nominal[0] == 1 && nominal[2] == 1,
          "nominals in Instantiated: 1");
    check(fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) == fmi2OK && fmi2EnterInitializationMode(c) == fmi2OK &&
              fmi2SetReal(c, PARAM_VR, N_PARAMS, PARAM_VALUE) == fmi2OK,
          "setup, Initialization Mode, parameters");
    double x[3], dx[3];
    check(fmi2GetContinuousStates(c, x, 3) == fmi2OK && fabs(x[2] - cos(PARAM_VALUE[5])) < 1e-15,
          "states in Initialization Mode follow rho0: k_z = %.17g", x[2]);
    check(fmi2GetDerivatives(c, dx, 3) == fmi2OK && (dx[0] != 0 || dx[1] != 0),
          "derivatives in Initialization Mode: %g %g %g", dx[0], dx[1], dx[2]);
    check(fmi2GetEventIndicators(c, NULL, 0) == fmi2OK, "no event indicators (ni = 0, NULL array)");
    fmi2EventInfo info;
    check(fmi2ExitInitializationMode(c) == fmi2OK && fmi2NewDiscreteStates(c, &info) == fmi2OK &&
              !info.newDiscreteStatesNeeded && fmi2EnterContinuousTimeMode(c) == fmi2OK,
          "Event Mode, no discrete states, Continuous-Time Mode");
    check(fmi2EnterEventMode(c) == fmi2OK && fmi2EnterContinuousTimeMode(c) == fmi2OK,
          "Continuous-Time -> Event -> Continuous-Time Mode");
    check(fmi2Terminate(c) == fmi2OK && fmi2GetContinuousStates(c, x, 3) == fmi2OK, "Terminate, states readable");
    refused(fmi2SetTime(c, 1.0), &env, "fmi2SetTime after Terminate", "not allowed in state Terminated");
    check(fmi2Reset(c) == fmi2OK && to_continuous_time2(c), "fmi2Reset keeps Model Exchange: back to Continuous-Time Mode");
    fmi2FreeInstance(c);

    check(cs_run2(cs_hourly), "Co-Simulation run, 30 days, hourly");
    check(me_run2(me_hourly), "Model Exchange run, RK4 of %g s over 30 days", RK4_STEP);
    double worst = 0.0, moved = 0.0;
    for (int h = 0; h < N_HOURS; h++) {
        worst = fmax(worst, angle(cs_hourly[h], me_hourly[h]));
        moved = fmax(moved, cs_hourly[h][6]);
    }
    check(moved > 5 * 3.14159265358979323846 / 180, "the axis drifts by %.3f deg in 30 days", moved * 57.29577951308232);
    check(worst < 1e-3 * ARCSEC, "RK4 on the ME interface agrees with Co-Simulation: %.3g arcsec", worst / ARCSEC);
}

typedef enum { AT_INSTANTIATED, AT_INITIALIZATION, AT_EVENT, AT_CONTINUOUS } Stage;

static fmi2Component at2(Env *env, Stage stage) {
    fmi2Component c = instantiate2(env, fmi2ModelExchange);
    fmi2EventInfo info;
    if (stage >= AT_INITIALIZATION) fmi2EnterInitializationMode(c);
    if (stage >= AT_EVENT) fmi2ExitInitializationMode(c);
    if (stage >= AT_CONTINUOUS) fmi2NewDiscreteStates(c, &info), fmi2EnterContinuousTimeMode(c);
    env->status = 0;
    return c;
}

static void group_me_illegal(void) {
    Env env;
    double x[3] = {0.3, 0.4, 0.8}, big[8];
    fmi2EventInfo info;
    fmi2Boolean a, b;
    struct {
        Stage stage;
        int call;
        const char *what, *part;
    } cases[] = {
        {AT_INSTANTIATED, 0, "fmi2SetTime in Instantiated", "not allowed in state Instantiated"},
        {AT_INSTANTIATED, 1, "fmi2SetContinuousStates in Instantiated", "not allowed in state Instantiated"},
        {AT_INSTANTIATED, 2, "fmi2GetDerivatives in Instantiated", "not allowed in state Instantiated"},
        {AT_INSTANTIATED, 3, "fmi2NewDiscreteStates in Instantiated", "not allowed in state Instantiated"},
        {AT_INITIALIZATION, 4, "fmi2EnterContinuousTimeMode in Initialization Mode", "Initialization Mode"},
        {AT_INITIALIZATION, 5, "fmi2CompletedIntegratorStep in Initialization Mode", "Initialization Mode"},
        {AT_EVENT, 1, "fmi2SetContinuousStates in Event Mode", "not allowed in state Event Mode"},
        {AT_EVENT, 5, "fmi2CompletedIntegratorStep in Event Mode", "not allowed in state Event Mode"},
        {AT_EVENT, 6, "fmi2EnterEventMode in Event Mode is allowed", ""},
        {AT_CONTINUOUS, 3, "fmi2NewDiscreteStates in Continuous-Time Mode", "Continuous-Time Mode"},
        {AT_CONTINUOUS, 4, "fmi2EnterContinuousTimeMode in Continuous-Time Mode", "Continuous-Time Mode"},
        {AT_CONTINUOUS, 7, "fmi2DoStep on a Model Exchange instance", "a Co-Simulation function"},
        {AT_CONTINUOUS, 8, "fmi2SetContinuousStates with nx = 2", "nx = 2, but NGDrift has 3"},
        {AT_CONTINUOUS, 9, "fmi2GetDerivatives with nx = 8", "nx = 8, but NGDrift has 3"},
        {AT_CONTINUOUS, 10, "fmi2SetContinuousStates with NaN", "x[1] (k_y) = nan is not finite"},
        {AT_CONTINUOUS, 11, "fmi2GetEventIndicators with ni = 1", "ni = 1, but NGDrift has 0"},
        {AT_CONTINUOUS, 12, "fmi2CompletedIntegratorStep with NULL enterEventMode", "enterEventMode is NULL"},
        {AT_EVENT, 13, "fmi2NewDiscreteStates(NULL)", "fmi2eventInfo is NULL"},
        {AT_CONTINUOUS, 14, "fmi2SetRealInputDerivatives on a Model Exchange instance", "a Co-Simulation function"},
        {AT_CONTINUOUS, 15, "fmi2GetDirectionalDerivative with a parameter as known", "is not a continuous state"},
        {AT_CONTINUOUS, 16, "fmi2GetDirectionalDerivative of an unknown vr", "unknown value reference"},
        {AT_CONTINUOUS, 17, "fmi2SetTime(NaN)", "time = nan is not finite"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        fmi2Component c = at2(&env, cases[k].stage);
        const fmi2ValueReference param = VR_m11, bad = MODEL_N_VARIABLES, der = VR_der_k_x;
        double seed = 1.0, out = 0.0, nan3[3] = {0.0, NAN, 0.0};
        fmi2Integer order = 1;
        fmi2Status status = fmi2OK;
        switch (cases[k].call) {
        case 0: status = fmi2SetTime(c, 1.0); break;
        case 1: status = fmi2SetContinuousStates(c, x, 3); break;
        case 2: status = fmi2GetDerivatives(c, big, 3); break;
        case 3: status = fmi2NewDiscreteStates(c, &info); break;
        case 4: status = fmi2EnterContinuousTimeMode(c); break;
        case 5: status = fmi2CompletedIntegratorStep(c, fmi2True, &a, &b); break;
        case 6: status = fmi2EnterEventMode(c); break;
        case 7: status = fmi2DoStep(c, 0.0, 60.0, fmi2True); break;
        case 8: status = fmi2SetContinuousStates(c, x, 2); break;
        case 9: status = fmi2GetDerivatives(c, big, 8); break;
        case 10: status = fmi2SetContinuousStates(c, nan3, 3); break;
        case 11: status = fmi2GetEventIndicators(c, big, 1); break;
        case 12: status = fmi2CompletedIntegratorStep(c, fmi2True, NULL, &b); break;
        case 13: status = fmi2NewDiscreteStates(c, NULL); break;
        case 14: status = fmi2SetRealInputDerivatives(c, &param, 1, &order, &seed); break;
        case 15: status = fmi2GetDirectionalDerivative(c, &der, 1, &param, 1, &seed, &out); break;
        case 16: status = fmi2GetDirectionalDerivative(c, &bad, 1, STATE_VR, 1, &seed, &out); break;
        default: status = fmi2SetTime(c, NAN); break;
        }
        if (cases[k].part[0]) refused(status, &env, cases[k].what, cases[k].part);
        else check(status == fmi2OK, "%s", cases[k].what);
        fmi2FreeInstance(c);
    }
    /* a Co-Simulation instance refuses the ME functions, and ME states */
    fmi2Component cs = instantiate2(&env, fmi2CoSimulation);
    start2(cs);
    refused(fmi2SetTime(cs, 1.0), &env, "fmi2SetTime on a Co-Simulation instance", "a Model Exchange function");
    fmi2FreeInstance(cs);
    cs = instantiate2(&env, fmi2CoSimulation);
    fmi2Component me = at2(&env, AT_CONTINUOUS);
    fmi2FMUstate state = NULL;
    Env cs_env;
    memset(&cs_env, 0, sizeof cs_env);
    fmi2GetFMUstate(me, &state);
    fmi2FreeInstance(cs);
    const fmi2CallbackFunctions functions = {logger2, calloc, free, NULL, &cs_env};
    cs = fmi2Instantiate("harness", fmi2CoSimulation, MODEL_GUID, "", &functions, fmi2False, fmi2False);
    refused(fmi2SetFMUstate(cs, state), &cs_env, "a Model Exchange state set into a Co-Simulation instance",
            "a state of a Model Exchange instance");
    fmi2FreeFMUstate(me, &state);
    fmi2FreeInstance(cs);
    fmi2FreeInstance(me);
}

static void group_me_jacobian(void) {
    Env env;
    fmi2Component c = instantiate2(&env, fmi2ModelExchange);
    to_continuous_time2(c);
    static const double POINTS[][4] = {{0.0, 0.4, -0.3, 0.8660254037844386},
                                       {12345.0, 0.1, 0.2, -0.97},
                                       {285120.0, -0.6, 0.7, 0.2},
                                       {1728000.0, 0.55, 0.5, 0.62}};
    static const double SEEDS[][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.3, -1.1, 0.6}};
    double worst = 0.0;
    int all_ok = 1;
    for (size_t p = 0; p < sizeof POINTS / sizeof POINTS[0]; p++) {
        for (size_t s = 0; s < sizeof SEEDS / sizeof SEEDS[0]; s++) {
            const double t = POINTS[p][0], *k = &POINTS[p][1], *v = SEEDS[s];
            const fmi2ValueReference der[3] = {VR_der_k_x, VR_der_k_y, VR_der_k_z};
            double analytic[3], plus[3], minus[3], y[3];
            const double h = 1e-5;
            all_ok &= rhs2(c, t, k, plus);
            all_ok &= fmi2GetDirectionalDerivative(c, der, 3, STATE_VR, 3, v, analytic) == fmi2OK;
            for (int i = 0; i < 3; i++) y[i] = k[i] + h * v[i];
            all_ok &= rhs2(c, t, y, plus);
            for (int i = 0; i < 3; i++) y[i] = k[i] - h * v[i];
            all_ok &= rhs2(c, t, y, minus);
            double scale = 0.0;
            for (int i = 0; i < 3; i++) scale = fmax(scale, fabs(analytic[i]));
            for (int i = 0; i < 3; i++)
                worst = fmax(worst, fabs(analytic[i] - (plus[i] - minus[i]) / (2 * h)) / scale);
        }
    }
    check(all_ok, "directional derivatives at 4 points x 4 seeds");
    check(worst < 1e-7, "d(der k)/dk . v against central differences: worst relative error %.3g", worst);
    fmi2FreeInstance(c);
}

static void group_me_state(void) {
    Env env;
    fmi2Component c = instantiate2(&env, fmi2ModelExchange);
    const double k1[3] = {0.3, 0.4, 0.8660254037844386}, k2[3] = {0.0, 0.0, 1.0};
    double before[N_OUT], after[N_OUT], dx[3];
    to_continuous_time2(c);
    rhs2(c, 7200.0, k1, dx);
    completed2(c);
    fmi2FMUstate state = NULL;
    size_t size = 0;
    check(fmi2GetFMUstate(c, &state) == fmi2OK && fmi2SerializedFMUstateSize(c, state, &size) == fmi2OK,
          "ME FMU state got, %zu bytes serialized", size);
    fmi2Byte *bytes = malloc(size);
    fmi2SerializeFMUstate(c, state, bytes, size);
    get2(c, before);
    rhs2(c, 99999.0, k2, dx);
    fmi2FMUstate copy = NULL;
    check(fmi2DeSerializeFMUstate(c, bytes, size, &copy) == fmi2OK && fmi2SetFMUstate(c, copy) == fmi2OK,
          "deserialized and set");
    get2(c, after);
    check(memcmp(before, after, sizeof before) == 0, "outputs and derivatives the same bits after restore");
    check(rhs2(c, 7300.0, k1, dx), "the restored instance is in Continuous-Time Mode");
    free(bytes);
    fmi2FreeFMUstate(c, &state);
    fmi2FreeFMUstate(c, &copy);
    fmi2FreeInstance(c);
}

static void group_me(void) {
    group_me_sequence();
    group_me_illegal();
    group_me_jacobian();
    group_me_state();
}

/* ---- FMI 3.0 --------------------------------------------------------------------------- */

static fmi3Instance instantiate3(Env *env, int model_exchange) {
    memset(env, 0, sizeof *env);
    if (model_exchange)
        return fmi3InstantiateModelExchange("harness3", MODEL_GUID, NULL, fmi3False, fmi3False, env, logger3);
    return fmi3InstantiateCoSimulation("harness3", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3False, fmi3False,
                                       NULL, 0, env, logger3, NULL);
}

static int start3(fmi3Instance c) {
    return fmi3EnterInitializationMode(c, fmi3True, 1e-12, 0.0, fmi3False, 0.0) == fmi3OK &&
           fmi3SetFloat64(c, PARAM_VR, N_PARAMS, PARAM_VALUE, N_PARAMS) == fmi3OK &&
           fmi3ExitInitializationMode(c) == fmi3OK;
}

static int rhs3(void *c, double t, const double x[3], double dx[3]) {
    return fmi3SetTime(c, t) == fmi3OK && fmi3SetContinuousStates(c, x, 3) == fmi3OK &&
           fmi3GetContinuousStateDerivatives(c, dx, 3) == fmi3OK;
}

static int completed3(void *c) {
    fmi3Boolean enter = fmi3True, terminate = fmi3True;
    return fmi3CompletedIntegratorStep(c, fmi3True, &enter, &terminate) == fmi3OK && !enter && !terminate;
}

static int get3(void *c, double *out) { return fmi3GetFloat64(c, OUT_VR, N_OUT, out, N_OUT) == fmi3OK; }

static int step3(fmi3Instance c, double t, double h) {
    fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True;
    double last = 0.0;
    return fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last) == fmi3OK && !event && !terminate &&
           !early && last == t + h;
}

static void group_fmi3(void) {
    Env env;
    if (cs_hourly[0][2] == 0.0) cs_run2(cs_hourly), me_run2(me_hourly);
    check(!strcmp(fmi3GetVersion(), "3.0"), "fmi3GetVersion: %s", fmi3GetVersion());

    fmi3Instance c = instantiate3(&env, 0);
    int ok = c && start3(c);
    for (int hour = 0; ok && hour < N_HOURS; hour++) ok = step3(c, hour * HOUR, HOUR) && get3(c, cs3_hourly[hour]);
    check(ok, "FMI 3.0 Co-Simulation run, 30 days, hourly");
    check(memcmp(cs_hourly, cs3_hourly, sizeof cs_hourly) == 0, "FMI 3.0 Co-Simulation: the FMI 2.0 bits");
    fmi3FMUState state = NULL, copy = NULL;
    size_t size = 0;
    check(fmi3GetFMUState(c, &state) == fmi3OK && fmi3SerializedFMUStateSize(c, state, &size) == fmi3OK,
          "FMU state of the FMI 3.0 instance, %zu bytes serialized", size);
    fmi3Byte *bytes = malloc(size);
    double first[24][N_OUT], second[24][N_OUT];
    ok = fmi3SerializeFMUState(c, state, bytes, size) == fmi3OK;
    for (int h = 0; ok && h < 24; h++) ok = step3(c, (N_HOURS + h) * HOUR, HOUR) && get3(c, first[h]);
    ok = ok && fmi3DeserializeFMUState(c, bytes, size, &copy) == fmi3OK && fmi3SetFMUState(c, copy) == fmi3OK;
    for (int h = 0; ok && h < 24; h++) ok = step3(c, (N_HOURS + h) * HOUR, HOUR) && get3(c, second[h]);
    check(ok && memcmp(first, second, sizeof first) == 0, "restored from serialized bytes: the same 24 hours");
    bytes[size / 2] ^= 1;
    fmi3FMUState damaged = NULL;
    refused(fmi3DeserializeFMUState(c, bytes, size, &damaged), &env, "damaged serialized bytes", "checksum mismatch");
    free(bytes);
    fmi3FreeFMUState(c, &state);
    fmi3FreeFMUState(c, &copy);
    fmi3FreeInstance(c);

    c = instantiate3(&env, 1);
    double x[3];
    fmi3Boolean flags[6];
    double next = 0.0;
    size_t n = 99;
    ok = c && fmi3GetNumberOfContinuousStates(c, &n) == fmi3OK && n == 3 && start3(c) &&
         fmi3UpdateDiscreteStates(c, &flags[0], &flags[1], &flags[2], &flags[3], &flags[4], &next) == fmi3OK &&
         !flags[0] && !flags[4] && fmi3EnterContinuousTimeMode(c) == fmi3OK &&
         fmi3GetContinuousStates(c, x, 3) == fmi3OK;
    ok = ok && rk4(c, rhs3, completed3, x, me3_hourly, get3);
    check(ok, "FMI 3.0 Model Exchange run, RK4 of %g s over 30 days", RK4_STEP);
    check(memcmp(me_hourly, me3_hourly, sizeof me_hourly) == 0, "FMI 3.0 Model Exchange: the FMI 2.0 bits");
    const fmi3ValueReference der = VR_der_k_x, param = VR_m11;
    double seed = 1.0, out = 0.0;
    check(fmi3GetDirectionalDerivative(c, &der, 1, STATE_VR, 1, &seed, 1, &out, 1) == fmi3OK && isfinite(out) &&
              out != 0.0,
          "fmi3GetDirectionalDerivative in Continuous-Time Mode: %g", out);
    refused(fmi3GetDirectionalDerivative(c, &der, 1, &param, 1, &seed, 1, &out, 1), &env,
            "fmi3GetDirectionalDerivative with a parameter as known", "is not a continuous state");
    fmi3FreeInstance(c);

    /* illegal calls, each on a fresh instance */
    fmi3Boolean b1, b2, b3;
    double last, values[4];
    fmi3Int32 i32;
    c = instantiate3(&env, 1);
    start3(c);
    refused(fmi3DoStep(c, 0.0, 60.0, fmi3True, &b1, &b2, &b3, &last), &env, "fmi3DoStep on a Model Exchange instance",
            "a Co-Simulation function, but the instance is Model Exchange");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    start3(c);
    refused(fmi3SetTime(c, 1.0), &env, "fmi3SetTime on a Co-Simulation instance", "a Model Exchange function");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    refused(fmi3ExitInitializationMode(c), &env, "fmi3ExitInitializationMode in Instantiated",
            "not allowed in state Instantiated");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    start3(c);
    refused(fmi3GetFloat64(c, STATE_VR, 3, values, 4), &env, "fmi3GetFloat64 with nValues = 4 for 3 scalars",
            "nValues = 4");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    start3(c);
    refused(fmi3GetInt32(c, STATE_VR, 1, &i32, 1), &env, "fmi3GetInt32 of a Float64", "of type Float64");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    start3(c);
    refused(fmi3EnterStepMode(c), &env, "fmi3EnterStepMode", "hasEventMode = false");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    start3(c);
    refused(fmi3GetIntervalDecimal(c, STATE_VR, 1, values, NULL), &env, "fmi3GetIntervalDecimal", "has no clocks");
    fmi3FreeInstance(c);
    c = instantiate3(&env, 0);
    fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    const double latitude = 2.0;
    const fmi3ValueReference latitude_vr = VR_latitude;
    refused(fmi3SetFloat64(c, &latitude_vr, 1, &latitude, 1), &env, "latitude = 2", "latitude = 2 rad is out of range");
    fmi3FreeInstance(c);
    memset(&env, 0, sizeof env);
    c = fmi3InstantiateCoSimulation("harness3", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3True, fmi3False, NULL, 0,
                                    &env, logger3, NULL);
    check(c == NULL && contains(env.message, "hasEventMode = false"), "eventModeUsed = true -> NULL: %s",
          env.message);
    c = fmi3InstantiateCoSimulation("harness3", "{wrong}", NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                    &env, logger3, NULL);
    check(c == NULL && contains(env.message, "instantiationToken"), "wrong instantiationToken -> NULL: %s",
          env.message);
    /* a NULL instance: every function refuses without touching it */
    check(fmi3EnterInitializationMode(NULL, 0, 0, 0, 0, 0) == fmi3Error && fmi3DoStep(NULL, 0, 1, 0, &b1, &b2, &b3, &last) == fmi3Error &&
              fmi3SetTime(NULL, 0) == fmi3Error && fmi3GetFloat64(NULL, STATE_VR, 1, values, 1) == fmi3Error &&
              fmi3GetFMUState(NULL, &state) == fmi3Error && fmi3Reset(NULL) == fmi3Error,
          "NULL instance -> fmi3Error");
    fmi3FreeInstance(NULL);
}

typedef struct {
    const char *name;
    void (*run)(void);
} Group;

static const Group GROUPS[] = {{"me", group_me}, {"fmi3", group_fmi3}};

int main(int argc, char **argv) {
    const int n_groups = (int)(sizeof GROUPS / sizeof GROUPS[0]);
    for (int a = 1; a < argc; a++) {
        int known = 0;
        for (int k = 0; k < n_groups; k++) known += strcmp(argv[a], GROUPS[k].name) == 0;
        if (!known) {
            fprintf(stderr, "unknown group %s; groups: me fmi3\n", argv[a]);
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
