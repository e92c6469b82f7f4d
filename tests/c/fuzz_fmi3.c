/*
 * Call-sequence fuzzer of the FMI 3.0 edition of one FMU (fmu_src/fmi/fmi3.c with the
 * model's staged sources), the FMI 3.0 counterpart of fuzz_fmi2.c; built by
 * tests/fuzz.py --edition 3 with libFuzzer or, with -DFUZZ_STANDALONE, its own
 * pseudo-random driver. Generic over the model: only the generated variable table.
 *
 * The input is a program: per operation an operation byte (one of the fmi3 functions
 * of Co-Simulation and Model Exchange, or a shortcut to Step Mode or Continuous-Time
 * Mode, or steps), an instance byte (one of N_SLOTS slots, possibly empty: a NULL
 * instance), then argument bytes choosing among interesting values: valid and invalid
 * value references and counts, nValues different from nValueReferences, NULL arrays,
 * NaN, +-Inf, +-DBL_MAX, bounds; FMU states got, set, serialized, deserialized from
 * serialized, patched and garbage bytes.
 *
 * Invariants (abort() on violation): every function returns a valid fmi3Status, the
 * logger gets a valid status, a category and a message; fmi3GetFloat64 returning
 * fmi3OK gives finite outputs; a valid instantiation returns an instance; bytes that
 * fmi3SerializeFMUState wrote deserialize again; fmi3DoStep that returns fmi3OK sets no
 * event, termination or early return flag, and lastSuccessfulTime is the step's end.
 * Everything is freed at the end of each input, so LeakSanitizer sees leaks.
 * FUZZ_TRACE=1 prints every call to stderr.
 *
 * Standalone driver (-DFUZZ_STANDALONE): fuzz_fmi3 [N [SEED [TIMEOUT]]] runs N
 * pseudo-random inputs and prints "N sequences, 0 crashes"; fuzz_fmi3 FILE... replays.
 */
#define _POSIX_C_SOURCE 200809L

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wstrict-prototypes" /* the standard's "()" callbacks */
#endif
#include "fmi3Functions.h"
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
#include "fmu_model.h"

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#define NORETURN __attribute__((noreturn))
#else
#define PRINTF_LIKE(f, a)
#define NORETURN
#endif

#define N_SLOTS 3
#define N_STATES 4
#define N_BLOBS 2
#define MAX_OPS 200
#define MAX_NVR (2 * MODEL_N_VARIABLES + 5)
#define NAN_D ((double)NAN)
#define INF_D ((double)INFINITY)
#define ME_STATES ARRAY_SIZE_OR_ONE(MODEL_N_STATES)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

typedef struct {
    const uint8_t *data;
    size_t size, pos;
} Reader;

static unsigned next_byte(Reader *r) { return r->pos < r->size ? r->data[r->pos++] : 0u; }
static unsigned pick(Reader *r, unsigned n) { return n > 1 ? next_byte(r) % n : 0u; }
static uint32_t next_u32(Reader *r) {
    uint32_t x = 0;
    for (int i = 0; i < 4; i++) x |= (uint32_t)next_byte(r) << (8 * i);
    return x;
}

typedef struct {
    fmi3Instance c;
    int me;
    double time;
} Slot;

static Slot slots[N_SLOTS];
static fmi3FMUState states[N_STATES];
static int state_owner[N_STATES];
static fmi3Byte *blobs[N_BLOBS];
static size_t blob_size[N_BLOBS];
static int trace = -1;
static long op_index;
static const char *op_name = "";

static void tracef(const char *format, ...) PRINTF_LIKE(1, 2);

static void tracef(const char *format, ...) {
    if (trace < 0) {
        const char *e = getenv("FUZZ_TRACE");
        trace = e && e[0] && strcmp(e, "0") != 0;
    }
    if (!trace) return;
    va_list args;
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
}

static void violation(const char *format, ...) PRINTF_LIKE(1, 2) NORETURN;

static void violation(const char *format, ...) {
    va_list args;
    va_start(args, format);
    fprintf(stderr, "\nFMI INVARIANT VIOLATED (operation %ld, %s): ", op_index, op_name);
    vfprintf(stderr, format, args);
    fprintf(stderr, "\n");
    va_end(args);
    fflush(stderr);
    abort();
}

static fmi3Status checked(fmi3Status status, const char *function) {
    tracef("  -> %s returned %d\n", function, (int)status);
    if ((int)status < (int)fmi3OK || (int)status > (int)fmi3Fatal)
        violation("%s returned %d, not an fmi3Status", function, (int)status);
    return status;
}

#define CALL(function, ...) checked(function(__VA_ARGS__), #function)

static void logger(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)environment;
    if (!message) violation("the logger got a NULL message");
    if (!category) violation("the logger got a NULL category with \"%s\"", message);
    if ((int)status < (int)fmi3OK || (int)status > (int)fmi3Fatal)
        violation("the logger got status %d with \"%s\"", (int)status, message);
    tracef("     [%s|%d] %s\n", category, (int)status, message);
}

/* ---- interesting values ------------------------------------------------------------ */

static double interesting_real(Reader *r, const VariableInfo *v) {
    static const double VALUES[] = {0.0, -0.0, 1.0, -1.0, 0.5, 1e-12, 1.5707963267948966, 3.141592653589793,
                                    60.0, 3600.0, 1e9, 1e300, -1e300, DBL_MAX, -DBL_MAX, DBL_MIN};
    switch (pick(r, 12)) {
    case 0: case 1: return v ? v->start : 0.0;
    case 2: return v && v->has_min ? v->min : -1.0;
    case 3: return v && v->has_max ? v->max : 1.0;
    case 4: return v && v->has_max ? nextafter(v->max, INF_D) : 2.0;
    case 5: return NAN_D;
    case 6: return INF_D;
    case 7: return -INF_D;
    default: return VALUES[pick(r, sizeof VALUES / sizeof VALUES[0])];
    }
}

static int64_t interesting_int(Reader *r, const VariableInfo *v) {
    static const int64_t VALUES[] = {0, 1, -1, 2, 3, 4, 5, INT32_MAX, INT32_MIN, INT64_MAX, INT64_MIN};
    switch (pick(r, 4)) {
    case 0: return v ? (int64_t)v->start : 0;
    default: return VALUES[pick(r, sizeof VALUES / sizeof VALUES[0])];
    }
}

static fmi3ValueReference pick_vr(Reader *r) {
    switch (pick(r, 8)) {
    case 6: return (fmi3ValueReference)MODEL_N_VARIABLES;
    case 7: return (fmi3ValueReference)next_u32(r);
    default: return (fmi3ValueReference)pick(r, MODEL_N_VARIABLES);
    }
}

static const VariableInfo *info_of(fmi3ValueReference vr) {
    return vr < (fmi3ValueReference)MODEL_N_VARIABLES ? &model_variables[vr] : NULL;
}

/* A heap array of n elements, or NULL when the input says so. */
static void *new_array(Reader *r, size_t n, size_t element) {
    if (pick(r, 12) == 0) return NULL;
    return calloc(n > 0 ? n : 1, element);
}

/* vr[] and its count; *n_values is nvr mostly, sometimes not (scalars must match). */
static fmi3ValueReference *make_vrs(Reader *r, size_t *nvr, size_t *n_values) {
    static const size_t COUNTS[] = {0, 1, 1, 2, 3, 7, MAX_NVR};
    *nvr = COUNTS[pick(r, sizeof COUNTS / sizeof COUNTS[0])];
    *n_values = pick(r, 8) == 0 ? *nvr + 1 : *nvr;
    fmi3ValueReference *vr = (fmi3ValueReference *)new_array(r, *nvr, sizeof *vr);
    for (size_t i = 0; vr && i < *nvr; i++) vr[i] = pick_vr(r);
    return vr;
}

/* ---- operations --------------------------------------------------------------------- */

enum {
    OP_INSTANTIATE_CS, OP_INSTANTIATE_ME, OP_FREE, OP_ENTER_INIT, OP_EXIT_INIT, OP_ENTER_EVENT, OP_TERMINATE,
    OP_RESET, OP_GET_FLOAT64, OP_SET_FLOAT64, OP_GET_INT, OP_SET_INT, OP_OTHER_TYPES, OP_GET_STATE, OP_SET_STATE,
    OP_FREE_STATE, OP_SERIALIZE, OP_DESERIALIZE, OP_DIRECTIONAL, OP_DO_STEP, OP_UPDATE_DISCRETE, OP_ENTER_CT,
    OP_COMPLETED, OP_SET_TIME, OP_SET_STATES, OP_STATE_ARRAYS, OP_NUMBERS, OP_NOT_PROVIDED, OP_DEBUG_LOGGING,
    OP_START_CS, OP_STEPS, OP_START_ME, OP_EULER, N_OPS
};

static const char *const OP_NAMES[N_OPS] = {
    "fmi3InstantiateCoSimulation", "fmi3InstantiateModelExchange", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3Terminate",
    "fmi3Reset", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32/Int64", "fmi3SetInt32/Int64",
    "other types", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState", "fmi3GetDirectionalDerivative", "fmi3DoStep", "fmi3UpdateDiscreteStates",
    "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime", "fmi3SetContinuousStates",
    "state arrays", "fmi3GetNumberOf*", "not provided", "fmi3SetDebugLogging", "start (Step Mode)", "steps",
    "start (Continuous-Time Mode)", "Euler steps"};

static void release_states_of(int slot) {
    for (int i = 0; i < N_STATES; i++)
        if (states[i] && state_owner[i] == slot) {
            CALL(fmi3FreeFMUState, slots[slot].c, &states[i]);
            if (states[i]) violation("fmi3FreeFMUState returned but left the state");
        }
}

static void op_free(int slot) {
    release_states_of(slot);
    tracef("fmi3FreeInstance(slot %d)\n", slot);
    fmi3FreeInstance(slots[slot].c);
    slots[slot].c = NULL;
}

static void op_instantiate(Reader *r, int slot, int me) {
    if (slots[slot].c) op_free(slot);
    char token[64];
    snprintf(token, sizeof token, "%s", MODEL_GUID);
    const char *name = "instance";
    int valid = !me || MODEL_N_STATES > 0;
    switch (pick(r, 8)) {
    case 0: name = NULL; valid = 0; break;
    case 1: name = ""; valid = 0; break;
    default: break;
    }
    switch (pick(r, 8)) {
    case 0: token[1] ^= 1; valid = 0; break;
    default: break;
    }
    const fmi3Boolean event_mode = pick(r, 8) == 0;
    const fmi3ValueReference required = 1;
    const size_t n_required = pick(r, 10) == 0 ? 1 : 0;
    if (!me && (event_mode || n_required)) valid = 0;
    const fmi3Boolean logging = (fmi3Boolean)pick(r, 2);
    tracef("%s(slot %d, name %s, valid %d)\n", me ? "fmi3InstantiateModelExchange" : "fmi3InstantiateCoSimulation",
           slot, name ? name : "NULL", valid);
    if (me)
        slots[slot].c = fmi3InstantiateModelExchange(name, token, NULL, fmi3False, logging, NULL, logger);
    else
        slots[slot].c = fmi3InstantiateCoSimulation(name, token, NULL, fmi3False, logging, event_mode, fmi3False,
                                                    &required, n_required, NULL, logger, NULL);
    if (valid && !slots[slot].c) violation("a valid instantiation returned NULL");
    if (!valid && slots[slot].c) violation("an invalid instantiation returned an instance");
    slots[slot].me = me;
    slots[slot].time = 0.0;
}

static void op_get_float64(Reader *r, Slot *s) {
    size_t nvr, n_values;
    fmi3ValueReference *vr = make_vrs(r, &nvr, &n_values);
    fmi3Float64 *values = (fmi3Float64 *)new_array(r, n_values, sizeof *values);
    tracef("fmi3GetFloat64(nvr %zu, nValues %zu)\n", nvr, n_values);
    const fmi3Status status = CALL(fmi3GetFloat64, s->c, vr, nvr, values, n_values);
    for (size_t i = 0; status == fmi3OK && vr && values && i < nvr; i++) {
        const VariableInfo *v = info_of(vr[i]);
        if (!v || v->type != VT_REAL) violation("fmi3GetFloat64 returned fmi3OK for vr %u", (unsigned)vr[i]);
        if (v->causality == CAUSALITY_OUTPUT && !isfinite(values[i]))
            violation("fmi3GetFloat64 returned fmi3OK and %s = %g", v->name, values[i]);
    }
    free(vr);
    free(values);
}

static void op_set_float64(Reader *r, Slot *s) {
    size_t nvr, n_values;
    fmi3ValueReference *vr = make_vrs(r, &nvr, &n_values);
    fmi3Float64 *values = (fmi3Float64 *)new_array(r, n_values, sizeof *values);
    for (size_t i = 0; values && i < n_values; i++) values[i] = interesting_real(r, vr && i < nvr ? info_of(vr[i]) : NULL);
    tracef("fmi3SetFloat64(nvr %zu, nValues %zu)\n", nvr, n_values);
    CALL(fmi3SetFloat64, s->c, vr, nvr, values, n_values);
    free(vr);
    free(values);
}

static void op_int(Reader *r, Slot *s, int set) {
    size_t nvr, n_values;
    fmi3ValueReference *vr = make_vrs(r, &nvr, &n_values);
    const int wide = (int)pick(r, 2);
    void *values = new_array(r, n_values, wide ? sizeof(fmi3Int64) : sizeof(fmi3Int32));
    for (size_t i = 0; set && values && i < n_values; i++) {
        const int64_t x = interesting_int(r, vr && i < nvr ? info_of(vr[i]) : NULL);
        if (wide) ((fmi3Int64 *)values)[i] = x;
        else ((fmi3Int32 *)values)[i] = (fmi3Int32)(x > INT32_MAX ? INT32_MAX : x < INT32_MIN ? INT32_MIN : x);
    }
    tracef("fmi3%sInt%s(nvr %zu, nValues %zu)\n", set ? "Set" : "Get", wide ? "64" : "32", nvr, n_values);
    if (set && wide) CALL(fmi3SetInt64, s->c, vr, nvr, (const fmi3Int64 *)values, n_values);
    else if (set) CALL(fmi3SetInt32, s->c, vr, nvr, (const fmi3Int32 *)values, n_values);
    else if (wide) CALL(fmi3GetInt64, s->c, vr, nvr, (fmi3Int64 *)values, n_values);
    else CALL(fmi3GetInt32, s->c, vr, nvr, (fmi3Int32 *)values, n_values);
    free(vr);
    free(values);
}

static void op_other_types(Reader *r, Slot *s) {
    size_t nvr, n_values;
    fmi3ValueReference *vr = make_vrs(r, &nvr, &n_values);
    double buffer[MAX_NVR + 1];
    fmi3String strings[MAX_NVR + 1] = {NULL};
    fmi3Binary binaries[MAX_NVR + 1] = {NULL};
    size_t sizes[MAX_NVR + 1] = {0};
    fmi3Boolean booleans[MAX_NVR + 1] = {0};
    memset(buffer, 0, sizeof buffer);
    const unsigned which = pick(r, 8);
    tracef("other type %u (nvr %zu)\n", which, nvr);
    switch (which) {
    case 0: CALL(fmi3GetBoolean, s->c, vr, nvr, booleans, n_values); break;
    case 1: CALL(fmi3SetBoolean, s->c, vr, nvr, booleans, n_values); break;
    case 2: CALL(fmi3GetString, s->c, vr, nvr, strings, n_values); break;
    case 3: CALL(fmi3SetString, s->c, vr, nvr, strings, n_values); break;
    case 4: CALL(fmi3GetBinary, s->c, vr, nvr, sizes, binaries, n_values); break;
    case 5: CALL(fmi3GetFloat32, s->c, vr, nvr, (fmi3Float32 *)buffer, n_values); break;
    case 6: CALL(fmi3SetUInt64, s->c, vr, nvr, (const fmi3UInt64 *)buffer, n_values); break;
    default: CALL(fmi3GetClock, s->c, vr, nvr, booleans); break;
    }
    free(vr);
}

static int free_state_slot(void) {
    for (int i = 0; i < N_STATES; i++)
        if (!states[i]) return i;
    return -1;
}

static int own_state(Reader *r, int slot) {
    const int i = (int)pick(r, N_STATES);
    return states[i] && state_owner[i] == slot ? i : -1;
}

static void op_get_state(Reader *r, Slot *s, int slot) {
    int i = own_state(r, slot);
    if (i < 0) i = free_state_slot();
    if (i < 0 || pick(r, 10) == 0) {
        tracef("fmi3GetFMUState(NULL)\n");
        CALL(fmi3GetFMUState, s->c, NULL);
        return;
    }
    tracef("fmi3GetFMUState(&state %d)\n", i);
    if (CALL(fmi3GetFMUState, s->c, &states[i]) == fmi3OK) {
        if (!states[i]) violation("fmi3GetFMUState returned fmi3OK and no state");
        state_owner[i] = slot;
    }
}

static void op_set_state(Reader *r, Slot *s, int slot) {
    const int i = own_state(r, slot);
    tracef("fmi3SetFMUState(%d)\n", i);
    CALL(fmi3SetFMUState, s->c, i >= 0 ? states[i] : NULL);
}

static void op_free_state(Reader *r, Slot *s, int slot) {
    const int i = own_state(r, slot);
    fmi3FMUState none = NULL;
    tracef("fmi3FreeFMUState(%d)\n", i);
    if (CALL(fmi3FreeFMUState, s->c, i >= 0 ? &states[i] : &none) == fmi3OK && i >= 0 && states[i])
        violation("fmi3FreeFMUState returned fmi3OK and left the state");
}

static void op_serialize(Reader *r, Slot *s, int slot) {
    const int i = own_state(r, slot);
    size_t needed = 0;
    if (i < 0 || CALL(fmi3SerializedFMUStateSize, s->c, states[i], &needed) != fmi3OK) {
        tracef("fmi3SerializedFMUStateSize(NULL state)\n");
        CALL(fmi3SerializedFMUStateSize, s->c, NULL, &needed);
        return;
    }
    const size_t size = pick(r, 6) == 0 ? needed - 1 : needed;
    fmi3Byte *bytes = (fmi3Byte *)malloc(size > 0 ? size : 1);
    tracef("fmi3SerializeFMUState(state %d, size %zu of %zu)\n", i, size, needed);
    if (CALL(fmi3SerializeFMUState, s->c, states[i], bytes, size) == fmi3OK && size == needed) {
        fmi3FMUState copy = NULL;
        if (CALL(fmi3DeserializeFMUState, s->c, bytes, size, &copy) != fmi3OK)
            violation("fmi3DeserializeFMUState refused the bytes fmi3SerializeFMUState wrote");
        CALL(fmi3FreeFMUState, s->c, &copy);
        const int b = (int)pick(r, N_BLOBS);
        free(blobs[b]);
        blobs[b] = bytes;
        blob_size[b] = size;
        return;
    }
    free(bytes);
}

static void op_deserialize(Reader *r, Slot *s, int slot) {
    const int b = (int)pick(r, N_BLOBS);
    size_t size = blob_size[b];
    fmi3Byte *bytes = NULL;
    if (blobs[b] && pick(r, 3)) {
        bytes = (fmi3Byte *)malloc(size);
        memcpy(bytes, blobs[b], size);
        if (pick(r, 2)) bytes[next_u32(r) % size] ^= (fmi3Byte)(1u << pick(r, 8));
    } else {
        size = 1 + pick(r, 64);
        bytes = (fmi3Byte *)malloc(size);
        for (size_t k = 0; k < size; k++) bytes[k] = (fmi3Byte)next_byte(r);
    }
    const int i = free_state_slot();
    fmi3FMUState fresh = NULL;
    tracef("fmi3DeserializeFMUState(%zu bytes)\n", size);
    if (CALL(fmi3DeserializeFMUState, s->c, bytes, size, &fresh) == fmi3OK) {
        if (!fresh) violation("fmi3DeserializeFMUState returned fmi3OK and no state");
        if (i >= 0) {
            states[i] = fresh;
            state_owner[i] = slot;
        } else {
            CALL(fmi3FreeFMUState, s->c, &fresh);
        }
    }
    free(bytes);
}

static void op_directional(Reader *r, Slot *s) {
    size_t n_unknown, n_known, n_seed, n_sensitivity;
    fmi3ValueReference *unknowns = make_vrs(r, &n_unknown, &n_sensitivity);
    fmi3ValueReference *knowns = make_vrs(r, &n_known, &n_seed);
    static const fmi3ValueReference STATES[ME_STATES] = MODEL_STATE_VRS;
    for (size_t i = 0; knowns && pick(r, 2) && i < n_known; i++) knowns[i] = STATES[i % ME_STATES];
    fmi3Float64 *seed = (fmi3Float64 *)new_array(r, n_seed, sizeof *seed);
    fmi3Float64 *sensitivity = (fmi3Float64 *)new_array(r, n_sensitivity, sizeof *sensitivity);
    for (size_t i = 0; seed && i < n_seed; i++) seed[i] = interesting_real(r, NULL);
    tracef("fmi3GetDirectionalDerivative(%zu unknowns, %zu knowns)\n", n_unknown, n_known);
    CALL(fmi3GetDirectionalDerivative, s->c, unknowns, n_unknown, knowns, n_known, seed, n_seed, sensitivity,
         n_sensitivity);
    free(unknowns);
    free(knowns);
    free(seed);
    free(sensitivity);
}

static fmi3Status do_step(Slot *s, double t, double h) {
    fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True;
    double last = NAN_D;
    tracef("fmi3DoStep(t %.17g, h %g)\n", t, h);
    const fmi3Status status = CALL(fmi3DoStep, s->c, t, h, fmi3True, &event, &terminate, &early, &last);
    if (status == fmi3OK) {
        if (event || terminate || early) violation("fmi3DoStep returned fmi3OK with an event or termination flag");
        if (!(fabs(last - (t + h)) <= 1e-9 * fmax(1.0, fabs(t + h))))
            violation("fmi3DoStep returned fmi3OK and lastSuccessfulTime %.17g, not the step's end", last);
        s->time = last;
    }
    return status;
}

static fmi3Status euler_step(Slot *s, double h) {
    double x[ME_STATES], dx[ME_STATES];
    fmi3Boolean enter = fmi3True, terminate = fmi3True;
    fmi3Status status;
    if ((status = CALL(fmi3GetContinuousStates, s->c, x, MODEL_N_STATES)) > fmi3Warning) return status;
    if ((status = CALL(fmi3GetContinuousStateDerivatives, s->c, dx, MODEL_N_STATES)) > fmi3Warning) return status;
    for (int i = 0; i < MODEL_N_STATES; i++) x[i] += h * dx[i];
    if ((status = CALL(fmi3SetTime, s->c, s->time + h)) > fmi3Warning) return status;
    s->time += h;
    if ((status = CALL(fmi3SetContinuousStates, s->c, x, MODEL_N_STATES)) > fmi3Warning) return status;
    status = CALL(fmi3CompletedIntegratorStep, s->c, fmi3True, &enter, &terminate);
    if (status <= fmi3Warning && (enter || terminate)) violation("an event in a model without events");
    return status;
}

static void start(Reader *r, Slot *s, int me) {
    const double t0 = pick(r, 4) == 0 ? 1000.0 : 0.0;
    tracef("start: fmi3EnterInitializationMode(%g), fmi3ExitInitializationMode%s\n", t0,
           me ? ", fmi3UpdateDiscreteStates, fmi3EnterContinuousTimeMode" : "");
    if (CALL(fmi3EnterInitializationMode, s->c, fmi3False, 0.0, t0, fmi3False, 0.0) == fmi3OK) s->time = t0;
    CALL(fmi3ExitInitializationMode, s->c);
    if (!me) return;
    fmi3Boolean a, b, c, d, e;
    double next;
    CALL(fmi3UpdateDiscreteStates, s->c, &a, &b, &c, &d, &e, &next);
    CALL(fmi3EnterContinuousTimeMode, s->c);
}

static void op_state_arrays(Reader *r, Slot *s) {
    static const size_t COUNTS[] = {MODEL_N_STATES, MODEL_N_STATES, 0, 1, MODEL_N_STATES + 1, 1000};
    const size_t n = COUNTS[pick(r, sizeof COUNTS / sizeof COUNTS[0])];
    fmi3Float64 *x = (fmi3Float64 *)new_array(r, n, sizeof *x);
    const unsigned which = pick(r, 4);
    tracef("state array %u (n %zu, %s)\n", which, n, x ? "array" : "NULL");
    fmi3Status status;
    switch (which) {
    case 0: CALL(fmi3GetContinuousStateDerivatives, s->c, x, n); break;
    case 1: CALL(fmi3GetContinuousStates, s->c, x, n); break;
    case 2: CALL(fmi3GetEventIndicators, s->c, x, n); break;
    default:
        status = CALL(fmi3GetNominalsOfContinuousStates, s->c, x, n);
        for (size_t i = 0; status == fmi3OK && x && i < n; i++)
            if (!(x[i] > 0 && isfinite(x[i]))) violation("a nominal is %g", x[i]);
        break;
    }
    free(x);
}

static void op_not_provided(Reader *r, Slot *s) {
    const fmi3ValueReference vr = pick_vr(r);
    double value = 0.0;
    fmi3IntervalQualifier qualifier;
    size_t n = 0;
    const fmi3Int32 order = 1;
    const unsigned which = pick(r, 9);
    tracef("not provided %u\n", which);
    switch (which) {
    case 0: CALL(fmi3GetAdjointDerivative, s->c, &vr, 1, &vr, 1, &value, 1, &value, 1); break;
    case 1: CALL(fmi3GetNumberOfVariableDependencies, s->c, vr, &n); break;
    case 2: CALL(fmi3EnterConfigurationMode, s->c); break;
    case 3: CALL(fmi3GetIntervalDecimal, s->c, &vr, 1, &value, &qualifier); break;
    case 4: CALL(fmi3EvaluateDiscreteStates, s->c); break;
    case 5: CALL(fmi3EnterStepMode, s->c); break;
    case 6: CALL(fmi3GetOutputDerivatives, s->c, &vr, pick(r, 2), &order, &value, 1); break;
    case 7: CALL(fmi3ActivateModelPartition, s->c, vr, 0.0); break;
    default: CALL(fmi3SetShiftDecimal, s->c, &vr, 1, &value); break;
    }
}

static void run_op(Reader *r, unsigned op, int slot) {
    Slot *s = &slots[slot];
    op_name = OP_NAMES[op];
    switch (op) {
    case OP_INSTANTIATE_CS: op_instantiate(r, slot, 0); break;
    case OP_INSTANTIATE_ME: op_instantiate(r, slot, 1); break;
    case OP_FREE: op_free(slot); break;
    case OP_ENTER_INIT: {
        const double t0 = interesting_real(r, NULL), tol = interesting_real(r, NULL);
        tracef("fmi3EnterInitializationMode(%g, tol %g)\n", t0, tol);
        if (CALL(fmi3EnterInitializationMode, s->c, (fmi3Boolean)pick(r, 2), tol, t0, (fmi3Boolean)pick(r, 2),
                 t0 + interesting_real(r, NULL)) == fmi3OK)
            s->time = t0;
        break;
    }
    case OP_EXIT_INIT: tracef("%s\n", op_name); CALL(fmi3ExitInitializationMode, s->c); break;
    case OP_ENTER_EVENT: tracef("%s\n", op_name); CALL(fmi3EnterEventMode, s->c); break;
    case OP_TERMINATE: tracef("%s\n", op_name); CALL(fmi3Terminate, s->c); break;
    case OP_RESET: tracef("%s\n", op_name); CALL(fmi3Reset, s->c); break;
    case OP_GET_FLOAT64: op_get_float64(r, s); break;
    case OP_SET_FLOAT64: op_set_float64(r, s); break;
    case OP_GET_INT: op_int(r, s, 0); break;
    case OP_SET_INT: op_int(r, s, 1); break;
    case OP_OTHER_TYPES: op_other_types(r, s); break;
    case OP_GET_STATE: op_get_state(r, s, slot); break;
    case OP_SET_STATE: op_set_state(r, s, slot); break;
    case OP_FREE_STATE: op_free_state(r, s, slot); break;
    case OP_SERIALIZE: op_serialize(r, s, slot); break;
    case OP_DESERIALIZE: op_deserialize(r, s, slot); break;
    case OP_DIRECTIONAL: op_directional(r, s); break;
    case OP_DO_STEP: {
        static const double H[] = {0.0, -1.0, 60.0, 3600.0, 1e300};
        const double t = pick(r, 4) ? s->time : interesting_real(r, NULL);
        do_step(s, t, pick(r, 4) ? H[pick(r, 5)] : interesting_real(r, NULL));
        break;
    }
    case OP_UPDATE_DISCRETE: {
        fmi3Boolean a, b, c, d, e;
        double next;
        const int null_one = pick(r, 6) == 0;
        tracef("%s(%s)\n", op_name, null_one ? "a NULL output" : "outputs");
        CALL(fmi3UpdateDiscreteStates, s->c, &a, null_one ? NULL : &b, &c, &d, &e, &next);
        break;
    }
    case OP_ENTER_CT: tracef("%s\n", op_name); CALL(fmi3EnterContinuousTimeMode, s->c); break;
    case OP_COMPLETED: {
        fmi3Boolean a, b;
        tracef("%s\n", op_name);
        CALL(fmi3CompletedIntegratorStep, s->c, (fmi3Boolean)pick(r, 2), pick(r, 6) ? &a : NULL, &b);
        break;
    }
    case OP_SET_TIME: {
        const double t = pick(r, 2) ? s->time + 60.0 * pick(r, 100) : interesting_real(r, NULL);
        tracef("fmi3SetTime(%g)\n", t);
        if (CALL(fmi3SetTime, s->c, t) == fmi3OK) s->time = t;
        break;
    }
    case OP_SET_STATES: {
        static const size_t COUNTS[] = {MODEL_N_STATES, MODEL_N_STATES, 0, 2, 1000};
        const size_t n = COUNTS[pick(r, 5)];
        fmi3Float64 *x = (fmi3Float64 *)new_array(r, n, sizeof *x);
        for (size_t i = 0; x && i < n; i++) x[i] = pick(r, 2) ? interesting_real(r, NULL) : 0.5 - 0.25 * (double)i;
        tracef("fmi3SetContinuousStates(n %zu)\n", n);
        CALL(fmi3SetContinuousStates, s->c, x, n);
        free(x);
        break;
    }
    case OP_STATE_ARRAYS: op_state_arrays(r, s); break;
    case OP_NUMBERS: {
        size_t n = 0;
        const int null_out = pick(r, 6) == 0;
        tracef("fmi3GetNumberOf*\n");
        if (pick(r, 2)) CALL(fmi3GetNumberOfContinuousStates, s->c, null_out ? NULL : &n);
        else CALL(fmi3GetNumberOfEventIndicators, s->c, null_out ? NULL : &n);
        break;
    }
    case OP_NOT_PROVIDED: op_not_provided(r, s); break;
    case OP_DEBUG_LOGGING: {
        static const fmi3String CATEGORIES[] = {"logStatusError", "logCalls", "nonsense", NULL};
        const size_t n = pick(r, 4);
        tracef("fmi3SetDebugLogging(n %zu)\n", n);
        CALL(fmi3SetDebugLogging, s->c, (fmi3Boolean)pick(r, 2), n, pick(r, 8) ? CATEGORIES : NULL);
        break;
    }
    case OP_START_CS: start(r, s, 0); break;
    case OP_STEPS:
        for (unsigned k = 0, n = 1 + pick(r, 8); k < n; k++)
            if (do_step(s, s->time, 3600.0) > fmi3Warning) break;
        break;
    case OP_START_ME: start(r, s, 1); break;
    default:
        for (unsigned k = 0, n = 1 + pick(r, 8); k < n; k++)
            if (euler_step(s, 600.0) > fmi3Warning) break;
        break;
    }
}

static void cleanup(void) {
    op_name = "cleanup";
    for (int k = 0; k < N_SLOTS; k++) {
        if (slots[k].c) op_free(k);
    }
    for (int i = 0; i < N_STATES; i++) {
        if (states[i]) violation("a state outlived its instance");
    }
    for (int b = 0; b < N_BLOBS; b++) {
        free(blobs[b]);
        blobs[b] = NULL;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Reader r = {data, size, 0};
    memset(slots, 0, sizeof slots);
    memset(states, 0, sizeof states);
    tracef("--- input of %zu bytes\n", size);
    const unsigned prelude = next_byte(&r);
    op_index = -1;
    for (int k = 0; k < (int)(prelude % (N_SLOTS + 1)); k++) {
        op_name = "prelude";
        const int me = (int)((prelude >> (2 + k)) & 1u) && MODEL_N_STATES > 0;
        slots[k].c = me ? fmi3InstantiateModelExchange("prelude", MODEL_GUID, NULL, fmi3False, fmi3False, NULL, logger)
                        : fmi3InstantiateCoSimulation("prelude", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3False,
                                                      fmi3False, NULL, 0, NULL, logger, NULL);
        if (!slots[k].c) violation("a valid instantiation returned NULL");
        slots[k].me = me;
        if ((prelude >> (5 + k)) & 1u) start(&r, &slots[k], me);
    }
    for (op_index = 0; op_index < MAX_OPS && r.pos < r.size; op_index++) {
        const unsigned op = pick(&r, N_OPS);
        const int slot = (int)pick(&r, N_SLOTS);
        tracef("#%ld slot %d: ", op_index, slot);
        run_op(&r, op, slot);
    }
    cleanup();
    return 0;
}

#ifdef FUZZ_STANDALONE

#include <signal.h>
#include <unistd.h>

#define MAX_INPUT_SIZE 2048

static uint64_t rng_state;
static unsigned long long run_seed;
static long run_index = -1;
static uint8_t input[MAX_INPUT_SIZE];
static size_t input_size;
static unsigned timeout_seconds = 30;

static uint64_t xorshift64(void) {
    uint64_t x = rng_state;
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    return rng_state = x;
}

static void save_crash_input(void) {
    static int saved;
    if (run_index < 0 || saved) return;
    saved = 1;
    char path[96];
    snprintf(path, sizeof path, "fuzz-crash-%llu-%ld", run_seed, run_index);
    FILE *file = fopen(path, "wb");
    if (file) {
        fwrite(input, 1, input_size, file);
        fclose(file);
    }
    fprintf(stderr, "crash in sequence %ld (seed %llu); its input is in %s\n", run_index, run_seed, path);
}

static void on_abort(int signal_number) {
    (void)signal_number;
    save_crash_input();
}

static void on_alarm(int signal_number) {
    (void)signal_number;
    fprintf(stderr, "\nTIMEOUT: sequence %ld ran longer than %u s\n", run_index, timeout_seconds);
    save_crash_input();
    signal(SIGABRT, SIG_DFL);
    abort();
}

int main(int argc, char **argv) {
    char *end = NULL;
    if (argc > 1) {
        (void)strtol(argv[1], &end, 10);
        if (*end != '\0') { /* replay files */
            for (int i = 1; i < argc; i++) {
                static uint8_t buffer[1 << 20];
                FILE *file = fopen(argv[i], "rb");
                if (!file) return 2;
                const size_t size = fread(buffer, 1, sizeof buffer, file);
                fclose(file);
                LLVMFuzzerTestOneInput(buffer, size);
            }
            printf("%d sequences, 0 crashes\n", argc - 1);
            return 0;
        }
    }
    const long n = argc > 1 ? strtol(argv[1], NULL, 10) : 1000;
    run_seed = argc > 2 ? strtoull(argv[2], NULL, 10) : 1;
    if (argc > 3) timeout_seconds = (unsigned)strtoul(argv[3], NULL, 10);
    rng_state = run_seed * 0x9E3779B97F4A7C15ULL + 0x2545F4914F6CDD1DULL;
    if (rng_state == 0) rng_state = 1;
    signal(SIGABRT, on_abort);
    signal(SIGALRM, on_alarm);
    for (run_index = 0; run_index < n; run_index++) {
        const uint64_t shape = xorshift64();
        input_size = 1 + (size_t)(shape % ((shape >> 32) % 4 == 0 ? MAX_INPUT_SIZE : 256));
        for (size_t i = 0; i < input_size; i += 8) {
            const uint64_t word = xorshift64();
            for (size_t j = 0; j < 8 && i + j < input_size; j++) input[i + j] = (uint8_t)(word >> (8 * j));
        }
        alarm(timeout_seconds);
        LLVMFuzzerTestOneInput(input, input_size);
        alarm(0);
    }
    run_index = -1;
    printf("%ld sequences, 0 crashes\n", n);
    return 0;
}

#endif /* FUZZ_STANDALONE */
