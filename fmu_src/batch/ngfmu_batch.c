/*
 * Batch runner of the gyro + compensator system for Monte Carlo runs (ngfmu.montecarlo).
 *
 * Loads the linux64 binaries of NGDrift and NGCompensator with dlopen (RTLD_LOCAL: both
 * export the same fmi2* names), instantiates one instance of each in an opaque handle and
 * reuses them across samples and calls with fmi2Reset. For each sample: reset, set the
 * parameters, initialise, then step both in lock-step over the caller's
 * communication points t_0 < ... < t_n (Gauss-Seidel, as ngfmu.system.run_driver: plant
 * step t_i -> t_i+1, k(t_i+1) set as k_meas, compensator step t_i -> t_i+1; the steps need
 * not be equal, so a run can end exactly at the requested time) and write the great-circle angle between k and k_hat,
 * atan2(|k x k_hat|, k . k_hat), at every output point into the caller's array.
 *
 * ngb_axis runs one model alone from given parameters and writes its axis at the caller's
 * output times: NGDrift's k (method < 0) or NGCompensator's prediction k_hat with the
 * given method (the forward model of a calibration, ngfmu.run.calibrate).
 *
 * Every function returns 0 on success and nonzero on failure, with a message in the
 * caller's buffer (the FMU's last logged message appended when there is one). A handle
 * whose instances failed is re-instantiated on the next sample.
 *
 * The sensor and random drift of NGDrift (ngb_set_noise, off by default): NGDrift's
 * noise parameters and a seed per sample are set with its parameters, its pick-off
 * readings k_meas (instead of k) are set as the compensator's k_meas, and the residual is
 * the angle between the reading and k_hat (as ngfmu.run.system's residual).
 *
 * ngb_histogram counts residuals into the Monte Carlo histogram's bins
 * (ngfmu.run.montecarlo.ResidualHistogram): the bin of a value is the number of the
 * caller's bin edges at or below it, so the counts are those of the caller's own binning
 * whatever this library's log10 would round to. It needs no handle.
 *
 * Not thread-safe per handle: use one handle per thread.
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#if defined(__GNUC__)
#define NGB_EXPORT __attribute__((visibility("default")))
#define NGB_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define NGB_EXPORT
#define NGB_PRINTF(a, b)
#endif

#define NGB_MESSAGE_SIZE 1024

/* Drift coefficients per run: m11 m12 m21 m22 m13 ... m16 m23 ... m26
 * (ngfmu.run.scenario.ALL_COEFFICIENTS), then latitude, rho0, sigma0. */
#define NGB_N_COEF 12
#define NGB_N_PAR (NGB_N_COEF + 3)

/* The value references the caller passes, in this order (ngb_open's vrs array). */
enum {
    VR_D_PAR, /* NGB_N_PAR of them */
    VR_D_KX = VR_D_PAR + NGB_N_PAR, VR_D_KY, VR_D_KZ,
    VR_C_PAR, /* NGB_N_PAR of them */
    VR_C_METHOD = VR_C_PAR + NGB_N_PAR,
    VR_C_KMX, VR_C_KMY, VR_C_KMZ,
    VR_C_KHX, VR_C_KHY, VR_C_KHZ,
    NGB_N_VRS
};

#define FMI2_USED_FUNCTIONS(X)                                                                 \
    X(Instantiate) X(FreeInstance) X(SetupExperiment) X(EnterInitializationMode)              \
    X(ExitInitializationMode) X(Terminate) X(Reset) X(GetReal) X(SetReal) X(SetInteger)       \
    X(DoStep)

#define DECLARE_MEMBER(name) fmi2##name##TYPE *name;
typedef struct {
    FMI2_USED_FUNCTIONS(DECLARE_MEMBER)
} Fmi2;
#undef DECLARE_MEMBER

/* What the logger keeps: the last message and its status. */
typedef struct {
    char text[NGB_MESSAGE_SIZE];
    int status;
} LastMessage;

typedef struct {
    void *library;
    Fmi2 fmi;
    char *guid;
    const char *name;
    fmi2Component component;
    int fresh; /* instantiated and never run: no fmi2Reset needed */
    LastMessage last;
    fmi2CallbackFunctions callbacks;
} Model;

/* NGDrift's noise parameters (ngb_set_noise): pickoff_noise, pickoff_period,
 * pickoff_resolution, coefficient_noise, coefficient_correlation_time,
 * coefficient_noise_period; then the value references of seed and k_meas_x, _y, _z. */
#define NGB_N_NOISE 6
enum { VR_N_SEED = NGB_N_NOISE, VR_N_KMX, NGB_N_NOISE_VRS = VR_N_KMX + 3 };

typedef struct {
    int on;
    fmi2ValueReference vr[NGB_N_NOISE_VRS];
    double values[NGB_N_NOISE];
    const int *seeds; /* one per sample of the next ngb_run, the caller's array */
} Noise;

typedef struct NgbHandle {
    Model plant, comp;
    fmi2ValueReference vr[NGB_N_VRS];
    Noise noise;
} NgbHandle;

typedef void (*GenericFunction)(void);

NGB_EXPORT int ngb_open(const char *plant_binary, const char *plant_guid, const char *comp_binary,
                        const char *comp_guid, const unsigned int *vrs, NgbHandle **out,
                        char *message, size_t message_size);
NGB_EXPORT void ngb_close(NgbHandle *handle);
NGB_EXPORT int ngb_set_noise(NgbHandle *handle, const unsigned int *vrs, const double *values,
                             const int *seeds, char *message, size_t message_size);
NGB_EXPORT int ngb_run(NgbHandle *handle, size_t n, const double *m_true, const double *m_estimate,
                       const int *method, const double *latitude, const double *rho0,
                       const double *sigma0, const double *times, size_t n_steps,
                       size_t output_every, double *residual, char *message,
                       size_t message_size);
NGB_EXPORT int ngb_histogram(const double *values, size_t n_rows, size_t n_columns,
                             const double *edges, size_t n_edges, int *index, int *count,
                             size_t *n_pairs, char *message, size_t message_size);
NGB_EXPORT int ngb_axis(NgbHandle *handle, int method, const double *m, double latitude,
                        double rho0, double sigma0, double tolerance, const double *times,
                        size_t n_times, double *k, char *message, size_t message_size);

static void report(char *message, size_t size, const char *format, ...) NGB_PRINTF(3, 4);

static void report(char *message, size_t size, const char *format, ...) {
    va_list args;
    if (!message || size == 0) return;
    va_start(args, format);
    vsnprintf(message, size, format, args);
    va_end(args);
}

/* The FMI logger: formats the variadic message (the FMUs pass "%s" and the text) and
 * keeps it as the instance's last message. */
static void logger(fmi2ComponentEnvironment environment, fmi2String instance_name,
                   fmi2Status status, fmi2String category, fmi2String message, ...) {
    LastMessage *last = environment;
    char text[NGB_MESSAGE_SIZE];
    va_list args;
    if (!last) return;
    va_start(args, message);
    if (message) {
        vsnprintf(text, sizeof text, message, args);
    } else {
        text[0] = '\0';
    }
    va_end(args);
    snprintf(last->text, sizeof last->text, "%s [%s]: %s", instance_name ? instance_name : "?",
             category ? category : "?", text);
    last->status = (int)status;
}

static GenericFunction resolve(void *library, const char *name) {
    GenericFunction function = NULL;
    void *address = dlsym(library, name);
    if (address) memcpy(&function, &address, sizeof function);
    return function;
}

static void unload(Model *model) {
    if (model->component) model->fmi.FreeInstance(model->component);
    model->component = NULL;
    if (model->library) dlclose(model->library);
    model->library = NULL;
    free(model->guid);
    model->guid = NULL;
}

static int instantiate(Model *model, char *message, size_t size) {
    model->last.text[0] = '\0';
    model->last.status = fmi2OK;
    model->component = model->fmi.Instantiate(model->name, fmi2CoSimulation, model->guid, NULL,
                                              &model->callbacks, fmi2False, fmi2False);
    if (!model->component) {
        report(message, size, "fmi2Instantiate of %s failed: %s", model->name,
               model->last.text[0] ? model->last.text : "(no message)");
        return 1;
    }
    model->fresh = 1;
    return 0;
}

static int load(Model *model, const char *name, const char *binary, const char *guid,
                char *message, size_t size) {
    int missing = 0;
    model->name = name;
    model->library = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!model->library) {
        report(message, size, "dlopen(\"%s\") failed: %s", binary, dlerror());
        return 1;
    }
#define RESOLVE(fn)                                                                            \
    model->fmi.fn = (fmi2##fn##TYPE *)resolve(model->library, "fmi2" #fn);                    \
    if (!model->fmi.fn) missing = 1;
    FMI2_USED_FUNCTIONS(RESOLVE)
#undef RESOLVE
    if (missing) {
        report(message, size, "%s does not export every FMI 2.0 function the runner uses", binary);
        return 1;
    }
    model->guid = malloc(strlen(guid) + 1);
    if (!model->guid) {
        report(message, size, "out of memory");
        return 1;
    }
    strcpy(model->guid, guid);
    model->callbacks.logger = logger;
    model->callbacks.allocateMemory = calloc;
    model->callbacks.freeMemory = free;
    model->callbacks.stepFinished = NULL;
    model->callbacks.componentEnvironment = &model->last;
    return instantiate(model, message, size);
}

int ngb_open(const char *plant_binary, const char *plant_guid, const char *comp_binary,
             const char *comp_guid, const unsigned int *vrs, NgbHandle **out, char *message,
             size_t message_size) {
    NgbHandle *handle;
    if (!plant_binary || !plant_guid || !comp_binary || !comp_guid || !vrs || !out) {
        report(message, message_size, "ngb_open: a required argument is NULL");
        return 1;
    }
    *out = NULL;
    handle = calloc(1, sizeof *handle);
    if (!handle) {
        report(message, message_size, "ngb_open: out of memory");
        return 1;
    }
    for (size_t i = 0; i < NGB_N_VRS; i++) handle->vr[i] = (fmi2ValueReference)vrs[i];
    if (load(&handle->plant, "NGDrift", plant_binary, plant_guid, message, message_size) ||
        load(&handle->comp, "NGCompensator", comp_binary, comp_guid, message, message_size)) {
        ngb_close(handle);
        return 1;
    }
    *out = handle;
    return 0;
}

void ngb_close(NgbHandle *handle) {
    if (!handle) return;
    unload(&handle->plant);
    unload(&handle->comp);
    free(handle);
}

/* The noise of the samples of the next ngb_run calls: vrs (NGB_N_NOISE_VRS value references
 * of NGDrift, see Noise), values (NGB_N_NOISE) and seeds (one per sample; the array must
 * stay valid until those calls return). vrs NULL turns the noise off. */
int ngb_set_noise(NgbHandle *handle, const unsigned int *vrs, const double *values, const int *seeds,
                  char *message, size_t message_size) {
    if (!handle) {
        report(message, message_size, "ngb_set_noise: handle is NULL");
        return 1;
    }
    handle->noise.on = 0;
    if (!vrs) return 0;
    if (!values || !seeds) {
        report(message, message_size, "ngb_set_noise: values or seeds is NULL");
        return 1;
    }
    for (size_t i = 0; i < NGB_N_NOISE_VRS; i++) handle->noise.vr[i] = (fmi2ValueReference)vrs[i];
    memcpy(handle->noise.values, values, sizeof handle->noise.values);
    handle->noise.seeds = seeds;
    handle->noise.on = 1;
    return 0;
}

/* 0 if status is fmi2OK; else the message names the call, the sample and the FMU's log. */
static int failed(fmi2Status status, Model *model, const char *call, size_t sample,
                  char *message, size_t size) {
    if (status == fmi2OK) return 0;
    report(message, size, "sample %zu: %s of %s returned status %d: %s", sample, call,
           model->name, (int)status, model->last.text[0] ? model->last.text : "(no message)");
    /* The instance may be in the error state: start afresh next time. */
    model->fmi.FreeInstance(model->component);
    model->component = NULL;
    return 1;
}

static int prepare(Model *model, size_t sample, char *message, size_t size) {
    if (!model->component && instantiate(model, message, size)) return 1;
    if (!model->fresh &&
        failed(model->fmi.Reset(model->component), model, "fmi2Reset", sample, message, size))
        return 1;
    model->fresh = 0;
    model->last.text[0] = '\0';
    return 0;
}

static double angle(const double a[3], const double b[3]) {
    double cx = a[1] * b[2] - a[2] * b[1];
    double cy = a[2] * b[0] - a[0] * b[2];
    double cz = a[0] * b[1] - a[1] * b[0];
    return atan2(sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

#define CHECK(model, call, what)                                                               \
    do {                                                                                       \
        if (failed((call), (model), (what), s, message, message_size)) return 2;               \
    } while (0)

int ngb_run(NgbHandle *handle, size_t n, const double *m_true, const double *m_estimate,
            const int *method, const double *latitude, const double *rho0, const double *sigma0,
            const double *times, size_t n_steps, size_t output_every, double *residual,
            char *message, size_t message_size) {
    if (!handle || !m_true || !m_estimate || !method || !latitude || !rho0 || !sigma0 ||
        !times || !residual) {
        report(message, message_size, "ngb_run: a required argument is NULL");
        return 1;
    }
    if (n_steps == 0 || output_every == 0 || n_steps % output_every != 0) {
        report(message, message_size,
               "ngb_run: need n_steps > 0 (got %zu) and output_every > 0 dividing n_steps "
               "(got %zu)", n_steps, output_every);
        return 1;
    }
    for (size_t i = 1; i <= n_steps; i++) {
        if (!isfinite(times[i - 1]) || !isfinite(times[i]) || !(times[i] > times[i - 1])) {
            report(message, message_size,
                   "ngb_run: times must be finite and increasing (times[%zu] = %g, "
                   "times[%zu] = %g)", i - 1, times[i - 1], i, times[i]);
            return 1;
        }
    }
    const fmi2ValueReference *vr = handle->vr;
    const fmi2ValueReference *plant_par = &vr[VR_D_PAR], *comp_par = &vr[VR_C_PAR];
    const Noise *noise = &handle->noise;
    /* what the compensator reads: the axis, or with the noise on NGDrift's readings */
    const fmi2ValueReference *axis = noise->on ? &noise->vr[VR_N_KMX] : &vr[VR_D_KX];
    const fmi2ValueReference *meas = &vr[VR_C_KMX], *hat = &vr[VR_C_KHX];
    const size_t n_out = n_steps / output_every + 1;
    const double start_time = times[0], stop_time = times[n_steps];
    Model *plant = &handle->plant, *comp = &handle->comp;

    for (size_t s = 0; s < n; s++) {
        double values[NGB_N_PAR], k[3], k_hat[3];
        double *row = residual + s * n_out;
        fmi2Integer method_value = method[s];
        if (prepare(plant, s, message, message_size) || prepare(comp, s, message, message_size))
            return 2;
        values[NGB_N_COEF] = latitude[s];
        values[NGB_N_COEF + 1] = rho0[s];
        values[NGB_N_COEF + 2] = sigma0[s];
        memcpy(values, m_true + NGB_N_COEF * s, NGB_N_COEF * sizeof *values);
        CHECK(plant, plant->fmi.SetReal(plant->component, plant_par, NGB_N_PAR, values),
              "fmi2SetReal (parameters)");
        if (noise->on) {
            const fmi2Integer seed = noise->seeds[s];
            CHECK(plant, plant->fmi.SetReal(plant->component, noise->vr, NGB_N_NOISE, noise->values),
                  "fmi2SetReal (noise parameters)");
            CHECK(plant, plant->fmi.SetInteger(plant->component, &noise->vr[VR_N_SEED], 1, &seed),
                  "fmi2SetInteger (seed)");
        }
        memcpy(values, m_estimate + NGB_N_COEF * s, NGB_N_COEF * sizeof *values);
        CHECK(comp, comp->fmi.SetReal(comp->component, comp_par, NGB_N_PAR, values),
              "fmi2SetReal (parameters)");
        CHECK(comp, comp->fmi.SetInteger(comp->component, &vr[VR_C_METHOD], 1, &method_value),
              "fmi2SetInteger (method)");
        CHECK(plant, plant->fmi.SetupExperiment(plant->component, fmi2False, 0.0, start_time,
                                                fmi2True, stop_time), "fmi2SetupExperiment");
        CHECK(comp, comp->fmi.SetupExperiment(comp->component, fmi2False, 0.0, start_time,
                                              fmi2True, stop_time), "fmi2SetupExperiment");
        CHECK(plant, plant->fmi.EnterInitializationMode(plant->component),
              "fmi2EnterInitializationMode");
        CHECK(plant, plant->fmi.ExitInitializationMode(plant->component),
              "fmi2ExitInitializationMode");
        CHECK(comp, comp->fmi.EnterInitializationMode(comp->component),
              "fmi2EnterInitializationMode");
        CHECK(comp, comp->fmi.ExitInitializationMode(comp->component),
              "fmi2ExitInitializationMode");
        CHECK(plant, plant->fmi.GetReal(plant->component, axis, 3, k), "fmi2GetReal (k or k_meas)");
        CHECK(comp, comp->fmi.GetReal(comp->component, hat, 3, k_hat), "fmi2GetReal (k_hat)");
        row[0] = angle(k, k_hat);
        for (size_t i = 1; i <= n_steps; i++) {
            double t = times[i - 1], h = times[i] - times[i - 1];
            CHECK(plant, plant->fmi.DoStep(plant->component, t, h, fmi2True), "fmi2DoStep");
            CHECK(plant, plant->fmi.GetReal(plant->component, axis, 3, k), "fmi2GetReal (k or k_meas)");
            CHECK(comp, comp->fmi.SetReal(comp->component, meas, 3, k), "fmi2SetReal (k_meas)");
            CHECK(comp, comp->fmi.DoStep(comp->component, t, h, fmi2True), "fmi2DoStep");
            if (i % output_every == 0) {
                CHECK(comp, comp->fmi.GetReal(comp->component, hat, 3, k_hat),
                      "fmi2GetReal (k_hat)");
                row[i / output_every] = angle(k, k_hat);
            }
        }
        CHECK(plant, plant->fmi.Terminate(plant->component), "fmi2Terminate");
        CHECK(comp, comp->fmi.Terminate(comp->component), "fmi2Terminate");
    }
    return 0;
}

/* One run of NGDrift (method < 0) or of NGCompensator with the method 0..4 from the start
 * time 0: coefficients m (NGB_N_COEF, in the order of ngb_run), the site and initial axis
 * (rad), the integrator tolerance (> 0; 0 for the FMU's own), output times (s, finite,
 * 0 <= times[0] < times[1] < ...). Writes the axis, k or k_hat, at each output time into
 * k (3 * n_times, row-wise). */
int ngb_axis(NgbHandle *handle, int method, const double *m, double latitude, double rho0,
             double sigma0, double tolerance, const double *times, size_t n_times, double *k,
             char *message, size_t message_size) {
    const size_t s = 0; /* the sample the messages of CHECK name */
    if (!handle || !m || !times || !k || n_times == 0) {
        report(message, message_size, "ngb_axis: a required argument is NULL or n_times is 0");
        return 1;
    }
    if (method > 4 || !(tolerance >= 0.0) || !isfinite(tolerance)) {
        report(message, message_size, "ngb_axis: method %d must be < 0 (NGDrift) or 0..4, "
               "tolerance %g must be >= 0", method, tolerance);
        return 1;
    }
    for (size_t i = 0; i < n_times; i++) {
        if (!isfinite(times[i]) || times[i] < 0.0 || (i > 0 && !(times[i] > times[i - 1]))) {
            report(message, message_size, "ngb_axis: times must be finite, >= 0 and increasing "
                   "(times[%zu] = %g)", i, times[i]);
            return 1;
        }
    }
    const int plant_only = method < 0;
    Model *model = plant_only ? &handle->plant : &handle->comp;
    const fmi2ValueReference *vr = handle->vr;
    const fmi2ValueReference *par = plant_only ? &vr[VR_D_PAR] : &vr[VR_C_PAR];
    const fmi2ValueReference *axis = plant_only ? &vr[VR_D_KX] : &vr[VR_C_KHX];
    double values[NGB_N_PAR];
    double t = 0.0;
    if (prepare(model, s, message, message_size)) return 2;
    memcpy(values, m, NGB_N_COEF * sizeof *values);
    values[NGB_N_COEF] = latitude;
    values[NGB_N_COEF + 1] = rho0;
    values[NGB_N_COEF + 2] = sigma0;
    CHECK(model, model->fmi.SetReal(model->component, par, NGB_N_PAR, values),
          "fmi2SetReal (parameters)");
    if (!plant_only) {
        fmi2Integer method_value = method;
        CHECK(model, model->fmi.SetInteger(model->component, &vr[VR_C_METHOD], 1, &method_value),
              "fmi2SetInteger (method)");
    }
    CHECK(model, model->fmi.SetupExperiment(model->component, tolerance > 0.0 ? fmi2True : fmi2False,
                                            tolerance, 0.0, fmi2True, times[n_times - 1]),
          "fmi2SetupExperiment");
    CHECK(model, model->fmi.EnterInitializationMode(model->component),
          "fmi2EnterInitializationMode");
    CHECK(model, model->fmi.ExitInitializationMode(model->component),
          "fmi2ExitInitializationMode");
    for (size_t i = 0; i < n_times; i++) {
        if (times[i] > t) {
            CHECK(model, model->fmi.DoStep(model->component, t, times[i] - t, fmi2True),
                  "fmi2DoStep");
            t = times[i];
        }
        CHECK(model, model->fmi.GetReal(model->component, axis, 3, k + 3 * i), "fmi2GetReal (k)");
    }
    CHECK(model, model->fmi.Terminate(model->component), "fmi2Terminate");
    return 0;
}

/* ---- the histogram of the residuals ---------------------------------------------------- */

/* Keys of the lookup table: the bits of a positive double shifted so that a key spans
 * 2^-NGB_KEY_BITS of an octave (256 per octave: 0.27 % wide, under a quarter of a bin of
 * 200 per decade, 1.16 %), so a key's values lie in at most two bins. */
#define NGB_KEY_BITS 8
#define NGB_MAX_KEYS (1u << 22) /* edges spanning up to 2^14 octaves */
/* Columns counted together (8 doubles: a cache line of a row). */
#define NGB_BLOCK 8

static uint64_t key_of(double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    return bits >> (52 - NGB_KEY_BITS);
}

/* The smallest double of a key (positive doubles: key k spans the bit patterns
 * k << shift ... ((k + 1) << shift) - 1, in increasing order of value). */
static double key_start(uint64_t key) {
    const uint64_t bits = key << (52 - NGB_KEY_BITS);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* The bin of x >= 0: the number of edges <= x (see ngb_histogram). */
static size_t bin_of(double x, const double *edges, size_t n_edges, const unsigned *below,
                     uint64_t first_key) {
    if (x < edges[0]) return 0;
    if (x >= edges[n_edges - 1]) return n_edges;
    size_t bin = below[key_of(x) - first_key];
    bin += x >= edges[bin]; /* a key holds at most one edge: no branch to mispredict */
    while (x >= edges[bin]) bin++; /* (in case it held more) stops at the last edge, > x */
    return bin;
}

/* values: n_rows x n_columns (row-wise), each finite and >= 0; edges: n_edges > 0, finite,
 * > 0 and strictly increasing. The bin of a value is the number of edges at or below it
 * (0 below edges[0], n_edges from the last edge on); the counts of column c and bin j have
 * the flat index c * (n_edges + 1) + j. Writes the nonzero counts in increasing order of
 * their flat index, *n_pairs of them, into index and count (room for n_rows * n_columns
 * each). */
int ngb_histogram(const double *values, size_t n_rows, size_t n_columns, const double *edges,
                  size_t n_edges, int *index, int *count, size_t *n_pairs, char *message,
                  size_t message_size) {
    if (!values || !edges || !index || !count || !n_pairs || n_edges == 0) {
        report(message, message_size, "ngb_histogram: a required argument is NULL or n_edges is 0");
        return 1;
    }
    *n_pairs = 0;
    const size_t n_bins = n_edges + 1;
    if (n_columns > 0 && n_bins > (size_t)INT_MAX / n_columns) {
        report(message, message_size, "ngb_histogram: %zu columns of %zu bins overflow the int indices",
               n_columns, n_bins);
        return 1;
    }
    for (size_t j = 0; j < n_edges; j++) {
        if (!isfinite(edges[j]) || !(edges[j] > 0.0) || (j > 0 && !(edges[j] > edges[j - 1]))) {
            report(message, message_size, "ngb_histogram: edges must be finite, > 0 and increasing "
                   "(edges[%zu] = %g)", j, edges[j]);
            return 1;
        }
    }
    for (size_t i = 0; i < n_rows * n_columns; i++) {
        if (!(values[i] >= 0.0) || !isfinite(values[i])) {
            report(message, message_size, "ngb_histogram: value [%zu, %zu] = %g is not finite and >= 0",
                   i / n_columns, i % n_columns, values[i]);
            return 1;
        }
    }
    const uint64_t first_key = key_of(edges[0]), n_keys = key_of(edges[n_edges - 1]) - first_key + 1;
    if (n_keys > NGB_MAX_KEYS) {
        report(message, message_size, "ngb_histogram: the edges span %g to %g, more than 2^14 octaves",
               edges[0], edges[n_edges - 1]);
        return 1;
    }
    /* below[k]: the number of edges below the smallest double of key first_key + k;
     * block: the counts of NGB_BLOCK columns, zero again after each block (a block's values
     * of a row are one cache line) */
    unsigned *below = malloc(n_keys * sizeof *below);
    int *block = calloc(NGB_BLOCK * n_bins, sizeof *block);
    if (!below || !block) {
        free(below);
        free(block);
        report(message, message_size, "ngb_histogram: out of memory");
        return 1;
    }
    for (size_t k = 0, j = 0; k < n_keys; k++) {
        const double start = key_start(first_key + k);
        while (j < n_edges && edges[j] < start) j++;
        below[k] = (unsigned)j;
    }
    size_t pairs = 0;
    for (size_t c0 = 0; c0 < n_columns; c0 += NGB_BLOCK) {
        const size_t width = n_columns - c0 < NGB_BLOCK ? n_columns - c0 : NGB_BLOCK;
        size_t lowest[NGB_BLOCK], highest[NGB_BLOCK];
        for (size_t b = 0; b < width; b++) {
            lowest[b] = n_bins;
            highest[b] = 0;
        }
        for (size_t r = 0; r < n_rows; r++) {
            const double *x = values + r * n_columns + c0;
            for (size_t b = 0; b < width; b++) {
                const size_t bin = bin_of(x[b], edges, n_edges, below, first_key);
                block[b * n_bins + bin]++;
                if (bin < lowest[b]) lowest[b] = bin;
                if (bin > highest[b]) highest[b] = bin;
            }
        }
        for (size_t b = 0; b < width; b++) {
            int *column = block + b * n_bins;
            for (size_t j = lowest[b]; j <= highest[b] && j < n_bins; j++) {
                if (!column[j]) continue;
                index[pairs] = (int)((c0 + b) * n_bins + j);
                count[pairs] = column[j];
                column[j] = 0;
                pairs++;
            }
        }
    }
    free(below);
    free(block);
    *n_pairs = pairs;
    return 0;
}
