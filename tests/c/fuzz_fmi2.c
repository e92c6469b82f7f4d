/*
 * Coverage-guided fuzzer of the FMI 2.0 API (Co-Simulation and, for the models with
 * continuous states, Model Exchange) of one FMU, linked
 * directly with its staged sources (no dlopen). Built by tests/fuzz.py and
 * tests/test_fuzz.py with -fsanitize=fuzzer,address,undefined (clang, libFuzzer),
 * or with -DFUZZ_STANDALONE and gcc's ASan/UBSan, where main() below feeds it
 * pseudo-random inputs.
 *
 * The input bytes are a program: a prelude byte (how many instances to create
 * with valid arguments, and which of them to initialize), then per operation an
 * operation byte (one of the 44 fmi2 functions, fmi2Instantiate and
 * fmi2FreeInstance among them, or one of four shortcuts that bring an instance to
 * Step Complete or Continuous-Time Mode or step it), an instance byte (one of N_SLOTS slots, possibly
 * empty, i.e. a NULL component), then argument bytes that choose among
 * interesting values: valid value references,
 * vr = MODEL_N_VARIABLES and 0xFFFFFFFF, nvr 0/1/many, NULL arrays, NaN, +-Inf,
 * +-DBL_MAX, +-0, subnormals, bounds, typical values; the current communication
 * point or another one and h from {0, -1, NaN, 1e-300, 60, 3600, 1e300}; FMU states
 * got, set, freed, serialized with right and wrong sizes, and deserialized from
 * serialized bytes, patched ones and raw garbage.
 *
 * The harness is generic over the model: it uses only the generated variable table
 * (MODEL_N_VARIABLES, model_variables[] with type and causality, MODEL_GUID) that
 * fmu_model.h includes, so the same file fuzzes every FMU of ngfmu.variables.MODELS.
 *
 * What the harness never does, because it would be the importer's undefined
 * behaviour and not the FMU's bug: pass a freed instance or a freed/foreign
 * FMUstate, pass an array shorter than nvr, claim a buffer size larger than the
 * buffer. NULL arrays with nvr > 0, wrong sizes of correct buffers, garbage bytes
 * to fmi2DeSerializeFMUstate and calls in the wrong state are legal abuse.
 *
 * Invariants checked here (abort() on violation, so the fuzzer reports a crash):
 *   - every fmi2 function returns a valid fmi2Status (0..4), every logger call has
 *     a valid status, a category and a message;
 *   - an fmi2GetReal that returns fmi2OK gives finite values for every output;
 *     so do fmi2GetRealStatus(fmi2LastSuccessfulTime) and the status strings;
 *   - fmi2Instantiate with valid arguments returns an instance;
 *   - fmi2FreeFMUstate that returns fmi2OK sets *FMUstate to NULL;
 *   - bytes that fmi2SerializeFMUstate wrote deserialize again (fmi2OK);
 *   - after fmi2Reset returns fmi2OK a standard run (fmi2SetupExperiment,
 *     initialization, 10 steps of 60 s, outputs read; in Model Exchange 10 explicit
 *     Euler steps through fmi2SetTime, fmi2GetDerivatives, fmi2SetContinuousStates,
 *     fmi2CompletedIntegratorStep) succeeds and a second fmi2Reset returns fmi2OK;
 *   - fmi2Instantiate with fmi2ModelExchange returns an instance exactly when the
 *     model has continuous states.
 * Calls on an instance whose state came from patched or garbage bytes take branches
 * of their own (tainted_call), so that libFuzzer keeps the inputs that get there.
 * All instances, FMU states and buffers are freed at the end of every input, so
 * LeakSanitizer sees what the FMU leaks. FUZZ_TRACE=1 prints every call to stderr.
 *
 * Standalone driver (-DFUZZ_STANDALONE):
 *   fuzz_fmi2 [N [SEED [TIMEOUT]]]
 *                          N pseudo-random inputs from a seeded xorshift generator;
 *                          prints "N sequences, 0 crashes" at the end; an input that
 *                          runs longer than TIMEOUT seconds (default 30, 0: no limit)
 *                          aborts as a hang
 *   fuzz_fmi2 FILE...      runs the inputs in FILEs (e.g. a libFuzzer crash file)
 * A crash in the standalone driver writes its input to fuzz-crash-<seed>-<index>.
 */
#define _POSIX_C_SOURCE 200809L

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#define NORETURN __attribute__((noreturn))
#else
#define PRINTF_LIKE(f, a)
#define NORETURN
#endif

#define N_SLOTS 3           /* live instances at most */
#define N_STATES 6          /* FMU states held at most */
#define N_BLOBS 3           /* serialized states held at most */
#define MAX_OPS 200         /* operations per input */
#define MAX_NVR (2 * MODEL_N_VARIABLES + 5)
#define STANDARD_STEPS 10
#define STANDARD_STEP 60.0
/* NAN and INFINITY are floats; the casts keep -Wdouble-promotion quiet */
#define NAN_D ((double)NAN)
#define INF_D ((double)INFINITY)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* ---- input decoding -------------------------------------------------------------- */

typedef struct {
    const uint8_t *data;
    size_t size, pos;
} Reader;

static unsigned next_byte(Reader *r) { return r->pos < r->size ? r->data[r->pos++] : 0u; }

static int exhausted(const Reader *r) { return r->pos >= r->size; }

/* A choice among n (1..256) alternatives. */
static unsigned pick(Reader *r, unsigned n) { return n > 1 ? next_byte(r) % n : 0u; }

static unsigned next_u16(Reader *r) {
    unsigned lo = next_byte(r);
    return lo | next_byte(r) << 8;
}

static uint32_t next_u32(Reader *r) {
    uint32_t x = 0;
    for (int i = 0; i < 4; i++) x |= (uint32_t)next_byte(r) << (8 * i);
    return x;
}

static double next_raw_double(Reader *r) {
    uint8_t bytes[8];
    double x;
    for (int i = 0; i < 8; i++) bytes[i] = (uint8_t)next_byte(r);
    memcpy(&x, bytes, sizeof x);
    return x;
}

/* ---- the harness's own state ----------------------------------------------------------- */

typedef struct {
    int slot;
    char name[256];      /* the instanceName the FMU must report */
    int name_known;
    long n_messages;
    char last[2048];
} Env;

typedef struct {
    fmi2Component c;
    Env env;
    double time;     /* current communication point as the harness knows it */
    int time_known;
    int tainted;     /* its state came from patched or garbage bytes */
    int me;          /* instantiated as fmi2ModelExchange */
} Slot;

typedef struct {
    fmi2FMUstate state; /* NULL: free entry */
    int owner;          /* slot of the instance it belongs to */
    double time;
    int time_known;
    int tainted;
} StateEntry;

typedef struct {
    fmi2Byte *bytes; /* NULL: free entry; bytes that fmi2SerializeFMUstate wrote */
    size_t size;
    double time;
    int time_known;
    int tainted;
} Blob;

static Slot slots[N_SLOTS];
static StateEntry states[N_STATES];
static Blob blobs[N_BLOBS];
static int trace = -1;
static long op_index;
static const char *op_name = "";

/* vr lists by type, and the independent variable (time), from the generated table */
static fmi2ValueReference vrs_of_type[3][MODEL_N_VARIABLES > 0 ? MODEL_N_VARIABLES : 1];
static int n_of_type[3];
static int vr_independent = -1;
static int table_ready;

static void prepare_table(void) {
    if (table_ready) return;
    for (int vr = 0; vr < MODEL_N_VARIABLES; vr++) {
        const VariableInfo *v = &model_variables[vr];
        vrs_of_type[v->type][n_of_type[v->type]++] = (fmi2ValueReference)vr;
        if (v->causality == CAUSALITY_INDEPENDENT && v->type == VT_REAL && vr_independent < 0) vr_independent = vr;
    }
    table_ready = 1;
}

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

static fmi2Status checked(fmi2Status status, const char *function) {
    const int value = (int)status;
    tracef("  -> %s returned %d\n", function, value);
    if (value < (int)fmi2OK || value > (int)fmi2Pending)
        violation("%s returned %d, not an fmi2Status", function, value);
    return status;
}

#define CALL(function, ...) checked(function(__VA_ARGS__), #function)

/* ---- the importer's callbacks ----------------------------------------------------------- */

static void logger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[2048];
    va_list args;
    if (!message) violation("the logger got a NULL message");
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    if ((int)status < (int)fmi2OK || (int)status > (int)fmi2Pending)
        violation("the logger got status %d with \"%s\"", (int)status, text);
    if (!category) violation("the logger got a NULL category with \"%s\"", text);
    if (!instanceName) violation("the logger got a NULL instanceName with \"%s\"", text);
    tracef("     [%s|%s|%d] %s\n", instanceName, category, (int)status, text);
    Env *env = (Env *)environment;
    if (!env) return;
    if (env->name_known && strcmp(instanceName, env->name) != 0)
        violation("the logger got instanceName \"%s\", the instance is \"%s\"", instanceName, env->name);
    env->n_messages++;
    snprintf(env->last, sizeof env->last, "%s", text);
}

/* ---- interesting values -------------------------------------------------------------- */

static const double TYPICAL[] = {1.0, -1.0, 0.5, 1e-3, 1e-12, 1.5707963267948966, 3.141592653589793,
                                 6.283185307179586, 60.0, 3600.0, 86400.0, 1e6, 1e9, -1e9, 7.292115e-5};

static double interesting_real(Reader *r, const VariableInfo *v) {
    switch (pick(r, 22)) {
    case 0: case 1: return v ? v->start : 0.0;
    case 2: return v && v->has_min ? v->min : -1.0;
    case 3: return v && v->has_max ? v->max : 1.0;
    case 4: return v && v->has_min && v->has_max ? 0.5 * (v->min + v->max) : 0.25;
    case 5: return v && v->has_min ? nextafter(v->min, -INF_D) : -DBL_MIN;
    case 6: return v && v->has_max ? nextafter(v->max, INF_D) : DBL_EPSILON;
    case 7: return NAN_D;
    case 8: return -NAN_D;
    case 9: return INF_D;
    case 10: return -INF_D;
    case 11: return DBL_MAX;
    case 12: return -DBL_MAX;
    case 13: return 0.0;
    case 14: return -0.0;
    case 15: return DBL_MIN;
    case 16: return DBL_MIN * DBL_EPSILON; /* the smallest subnormal */
    case 17: return -DBL_MIN * DBL_EPSILON;
    case 18: return 1e300;
    case 19: return -1e300;
    case 20: return next_raw_double(r);
    default: return TYPICAL[pick(r, sizeof TYPICAL / sizeof TYPICAL[0])];
    }
}

static fmi2Integer clamp_int(double x) {
    return x <= INT_MIN ? INT_MIN : x >= INT_MAX ? INT_MAX : (fmi2Integer)x;
}

static fmi2Integer interesting_integer(Reader *r, const VariableInfo *v) {
    switch (pick(r, 14)) {
    case 0: case 1: return v ? clamp_int(v->start) : 0;
    case 2: return v && v->has_min ? clamp_int(v->min) : 0;
    case 3: return v && v->has_max ? clamp_int(v->max) : 1;
    case 4: return v && v->has_min ? clamp_int(v->min - 1) : -1;
    case 5: return v && v->has_max ? clamp_int(v->max + 1) : 2;
    case 6: return 0;
    case 7: return 1;
    case 8: return -1;
    case 9: return INT_MAX;
    case 10: return INT_MIN;
    case 11: return (fmi2Integer)pick(r, 8);
    default: return (fmi2Integer)next_u32(r);
    }
}

static fmi2Boolean interesting_boolean(Reader *r) {
    static const fmi2Boolean VALUES[] = {fmi2False, fmi2True, fmi2True, fmi2False, 2, -1, INT_MAX, INT_MIN};
    return VALUES[pick(r, sizeof VALUES / sizeof VALUES[0])];
}

static fmi2ValueReference pick_vr(Reader *r, int type) {
    switch (pick(r, 10)) {
    case 0: case 1: case 2: case 3: case 4:
        if (type >= 0 && n_of_type[type] > 0) return vrs_of_type[type][pick(r, (unsigned)n_of_type[type])];
        /* no variable of that type: any valid one */
        return MODEL_N_VARIABLES > 0 ? (fmi2ValueReference)pick(r, MODEL_N_VARIABLES) : 0;
    case 5: case 6:
        return MODEL_N_VARIABLES > 0 ? (fmi2ValueReference)pick(r, MODEL_N_VARIABLES) : 0;
    case 7: return (fmi2ValueReference)MODEL_N_VARIABLES;
    case 8: return (fmi2ValueReference)0xFFFFFFFFu;
    default: return (fmi2ValueReference)next_u32(r);
    }
}

static size_t pick_count(Reader *r, int type) {
    switch (pick(r, 8)) {
    case 0: return 0;
    case 1: case 2: return 1;
    case 3: return 2;
    case 4: return type >= 0 && n_of_type[type] > 0 ? (size_t)n_of_type[type] : 3;
    case 5: return MAX_NVR;
    default: return 1 + pick(r, MAX_NVR);
    }
}

/* A heap array (so that AddressSanitizer sees every overrun) of count elements, or NULL
 * when the input says so. */
static void *new_array(Reader *r, size_t count, size_t element, int may_be_null) {
    if (may_be_null && pick(r, 12) == 0) return NULL;
    return calloc(count > 0 ? count : 1, element);
}

/* The vr array of a get/set call: type < 0 means any type. *nvr is set. */
static fmi2ValueReference *make_vrs(Reader *r, int type, size_t *nvr) {
    *nvr = pick_count(r, type);
    fmi2ValueReference *vr = (fmi2ValueReference *)new_array(r, *nvr, sizeof *vr, 1);
    if (!vr) return NULL;
    if (pick(r, 4) == 0 && type >= 0 && n_of_type[type] > 0) { /* all variables of the type, in order */
        for (size_t i = 0; i < *nvr; i++) vr[i] = vrs_of_type[type][i % (size_t)n_of_type[type]];
        return vr;
    }
    for (size_t i = 0; i < *nvr; i++) vr[i] = pick_vr(r, type);
    return vr;
}

static const VariableInfo *info_of(fmi2ValueReference vr) {
    return vr < (fmi2ValueReference)MODEL_N_VARIABLES ? &model_variables[vr] : NULL;
}

static double current_time(Slot *s) {
    if (s->time_known) return s->time;
    /* unknown after an error or a patched state: ask the FMU (an error here is fine too) */
    if (vr_independent >= 0 && s->c) {
        fmi2ValueReference vr = (fmi2ValueReference)vr_independent;
        double t = 0.0;
        if (CALL(fmi2GetReal, s->c, &vr, 1, &t) == fmi2OK && isfinite(t)) {
            s->time = t;
            s->time_known = 1;
            return t;
        }
    }
    return 0.0;
}

/* ---- FMU states and serialized bytes ------------------------------------------------------ */

static StateEntry *free_state_entry(void) {
    for (int i = 0; i < N_STATES; i++)
        if (!states[i].state) return &states[i];
    return NULL;
}

/* Frees the state with its owner; the entry is empty afterwards unless the FMU refused. */
static void release_state(StateEntry *e) {
    if (!e->state) return;
    tracef("fmi2FreeFMUstate(slot %d, state %d) [cleanup]\n", e->owner, (int)(e - states));
    fmi2Status status = CALL(fmi2FreeFMUstate, slots[e->owner].c, &e->state);
    if (status == fmi2OK && e->state) violation("fmi2FreeFMUstate returned fmi2OK but left *FMUstate non-NULL");
    /* a refusal leaves the state allocated: LeakSanitizer reports it as the FMU's leak */
    e->state = NULL;
}

static void release_states_of(int slot) {
    for (int i = 0; i < N_STATES; i++)
        if (states[i].state && states[i].owner == slot) release_state(&states[i]);
}

/* A state of this instance chosen by the input, or NULL (now and then, or when it has none). */
static StateEntry *pick_own_state(Reader *r, int slot) {
    StateEntry *own[N_STATES];
    unsigned n = 0;
    for (int i = 0; i < N_STATES; i++)
        if (states[i].state && states[i].owner == slot) own[n++] = &states[i];
    if (n == 0) return NULL;
    const unsigned k = pick(r, n + 1);
    return k < n ? own[k] : NULL;
}

/* Stores a state the FMU handed out; frees it at once when the table is full. */
static void keep_state(int slot, fmi2FMUstate state, double time, int time_known, int tainted) {
    StateEntry *e = free_state_entry();
    if (!e) {
        fmi2Status status = CALL(fmi2FreeFMUstate, slots[slot].c, &state);
        if (status == fmi2OK && state) violation("fmi2FreeFMUstate returned fmi2OK but left *FMUstate non-NULL");
        return;
    }
    e->state = state;
    e->owner = slot;
    e->time = time;
    e->time_known = time_known;
    e->tainted = tainted;
}

static void keep_blob(const fmi2Byte *bytes, size_t size, double time, int time_known, int tainted) {
    Blob *b = NULL;
    for (int i = 0; i < N_BLOBS && !b; i++)
        if (!blobs[i].bytes) b = &blobs[i];
    if (!b) {
        b = &blobs[0];
        free(b->bytes);
    }
    b->bytes = (fmi2Byte *)malloc(size > 0 ? size : 1);
    if (!b->bytes) return;
    memcpy(b->bytes, bytes, size);
    b->size = size;
    b->time = time;
    b->time_known = time_known;
    b->tainted = tainted;
}

/* A call on an instance whose state came from patched or garbage bytes: a branch of its
 * own per status, so that libFuzzer keeps and mutates the inputs that get there. */
static void tainted_call(const char *function, fmi2Status status) {
    switch (status) {
    case fmi2OK: tracef("  (%s fmi2OK on a state from patched bytes)\n", function); break;
    case fmi2Warning: tracef("  (%s fmi2Warning on a state from patched bytes)\n", function); break;
    case fmi2Error: tracef("  (%s fmi2Error on a state from patched bytes)\n", function); break;
    default: tracef("  (%s status %d on a state from patched bytes)\n", function, (int)status); break;
    }
}

/* ---- invariants that need a sequence of calls ------------------------------------------- */

static void require(fmi2Status status, int allow_warning, const char *what) {
    if (status == fmi2OK || (allow_warning && status == fmi2Warning)) return;
    violation("after fmi2Reset returned fmi2OK, %s returned %d in the standard run", what, (int)status);
}

static void check_outputs_finite(fmi2Component c, const char *when) {
    for (int i = 0; i < n_of_type[VT_REAL]; i++) {
        const fmi2ValueReference vr = vrs_of_type[VT_REAL][i];
        if (model_variables[vr].causality != CAUSALITY_OUTPUT) continue;
        double x = 0.0;
        require(CALL(fmi2GetReal, c, &vr, 1, &x), 1, "fmi2GetReal");
        if (!isfinite(x)) violation("%s: output %s = %g is not finite", when, model_variables[vr].name, x);
    }
}

#define ME_STATES ARRAY_SIZE_OR_ONE(MODEL_N_STATES)

/* One explicit Euler step of an ME instance in Continuous-Time Mode. */
static fmi2Status euler_step(fmi2Component c, double t, double h) {
    double x[ME_STATES], dx[ME_STATES];
    fmi2Boolean enter_event = fmi2True, terminate = fmi2True;
    fmi2Status status = CALL(fmi2SetTime, c, t);
    if (status > fmi2Warning) return status;
    if ((status = CALL(fmi2GetContinuousStates, c, x, MODEL_N_STATES)) > fmi2Warning) return status;
    if ((status = CALL(fmi2GetDerivatives, c, dx, MODEL_N_STATES)) > fmi2Warning) return status;
    for (int i = 0; i < MODEL_N_STATES; i++) x[i] += h * dx[i];
    if ((status = CALL(fmi2SetTime, c, t + h)) > fmi2Warning) return status;
    if ((status = CALL(fmi2SetContinuousStates, c, x, MODEL_N_STATES)) > fmi2Warning) return status;
    status = CALL(fmi2CompletedIntegratorStep, c, fmi2True, &enter_event, &terminate);
    if (status <= fmi2Warning && (enter_event || terminate))
        violation("fmi2CompletedIntegratorStep asks for an event or the end of a model without events");
    return status;
}

/* setup with defaults, initialization, ten steps, outputs, and fmi2Reset again */
static void standard_run(Slot *s) {
    fmi2Component c = s->c;
    tracef("standard run after fmi2Reset\n");
    require(CALL(fmi2SetupExperiment, c, fmi2False, 0.0, 0.0, fmi2False, 0.0), 0, "fmi2SetupExperiment");
    require(CALL(fmi2EnterInitializationMode, c), 0, "fmi2EnterInitializationMode");
    require(CALL(fmi2ExitInitializationMode, c), 1, "fmi2ExitInitializationMode");
    if (s->me) {
        fmi2EventInfo info;
        require(CALL(fmi2NewDiscreteStates, c, &info), 0, "fmi2NewDiscreteStates");
        if (info.newDiscreteStatesNeeded || info.terminateSimulation || info.nextEventTimeDefined)
            violation("fmi2NewDiscreteStates reports events of a model without events");
        require(CALL(fmi2EnterContinuousTimeMode, c), 0, "fmi2EnterContinuousTimeMode");
    }
    for (int i = 0; i < STANDARD_STEPS; i++)
        require(s->me ? euler_step(c, i * STANDARD_STEP, STANDARD_STEP)
                      : CALL(fmi2DoStep, c, i * STANDARD_STEP, STANDARD_STEP, fmi2True), 1,
                s->me ? "an Euler step" : "fmi2DoStep");
    check_outputs_finite(c, "standard run after fmi2Reset");
    require(CALL(fmi2Reset, c), 0, "the second fmi2Reset");
    s->time = 0.0;
    s->time_known = 1;
    s->tainted = 0;
}

/* ---- the operations ------------------------------------------------------------------- */

enum {
    OP_GET_TYPES_PLATFORM, OP_GET_VERSION, OP_SET_DEBUG_LOGGING, OP_INSTANTIATE, OP_FREE_INSTANCE,
    OP_SETUP_EXPERIMENT, OP_ENTER_INITIALIZATION_MODE, OP_EXIT_INITIALIZATION_MODE, OP_TERMINATE, OP_RESET,
    OP_GET_REAL, OP_GET_INTEGER, OP_GET_BOOLEAN, OP_GET_STRING, OP_SET_REAL, OP_SET_INTEGER, OP_SET_BOOLEAN,
    OP_SET_STRING, OP_GET_FMU_STATE, OP_SET_FMU_STATE, OP_FREE_FMU_STATE, OP_SERIALIZED_FMU_STATE_SIZE,
    OP_SERIALIZE_FMU_STATE, OP_DESERIALIZE_FMU_STATE, OP_GET_DIRECTIONAL_DERIVATIVE,
    OP_SET_REAL_INPUT_DERIVATIVES, OP_GET_REAL_OUTPUT_DERIVATIVES, OP_DO_STEP, OP_CANCEL_STEP, OP_GET_STATUS,
    OP_GET_REAL_STATUS, OP_GET_INTEGER_STATUS, OP_GET_BOOLEAN_STATUS, OP_GET_STRING_STATUS,
    OP_ENTER_EVENT_MODE, OP_NEW_DISCRETE_STATES, OP_ENTER_CONTINUOUS_TIME_MODE, OP_COMPLETED_INTEGRATOR_STEP,
    OP_SET_TIME, OP_SET_CONTINUOUS_STATES, OP_GET_DERIVATIVES, OP_GET_EVENT_INDICATORS, OP_GET_CONTINUOUS_STATES,
    OP_GET_NOMINALS,
    /* shortcuts, so that random inputs reach Step Complete or Continuous-Time Mode often */
    OP_START, OP_STEPS, OP_ME_START, OP_ME_STEPS,
    N_OPS
};

static const char *const OP_NAMES[N_OPS] = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus", "fmi2EnterEventMode", "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates", "start (setup, initialization)", "steps",
    "start (setup, initialization, Continuous-Time Mode)", "Euler steps"};

static const char *const CATEGORY_CHOICES[] = {"logStatusError", "logStatusWarning", "logStatusDiscard",
                                               "logModel", "logCalls", "logEvents", "", NULL};

static void op_set_debug_logging(Reader *r, Slot *s) {
    const fmi2Boolean on = interesting_boolean(r);
    const size_t n = pick(r, 7);
    fmi2String *categories = (fmi2String *)new_array(r, n, sizeof *categories, 1);
    for (size_t i = 0; categories && i < n; i++)
        categories[i] = CATEGORY_CHOICES[pick(r, sizeof CATEGORY_CHOICES / sizeof CATEGORY_CHOICES[0])];
    tracef("fmi2SetDebugLogging(on %d, n %zu, %s)\n", (int)on, n, categories ? "categories" : "NULL");
    CALL(fmi2SetDebugLogging, s->c, on, n, categories);
    free(categories);
}

static void op_free_instance(Slot *s, int slot) {
    tracef("fmi2FreeInstance(slot %d)\n", slot);
    release_states_of(slot);
    fmi2FreeInstance(s->c); /* NULL when the slot is empty: a legal no-op */
    s->c = NULL;
    s->env.name_known = 0;
    s->time_known = 0;
    s->tainted = 0;
    s->me = 0;
}

static void op_instantiate(Reader *r, Slot *s, int slot) {
    static const char LONG_NAME[] =
        "a rather long instance name %s %n ## #r1# that repeats: "
        "abcdefghijklmnopqrstuvwxyzabcdefghijklmnopqrstuvwxyzabcdefghijklmnopqrstuvwxyz";
    char guid_variant[64];
    char name[96];
    const char *guid;
    const char *resources;
    fmi2String name_arg;
    fmi2Type type = fmi2CoSimulation;
    int valid = 1;

    if (s->c) op_free_instance(s, slot); /* free, then re-instantiate */

    switch (pick(r, 8)) {
    case 0: name_arg = NULL; valid = 0; break;
    case 1: name_arg = ""; valid = 0; break;
    case 2: name_arg = LONG_NAME; break;
    default: snprintf(name, sizeof name, "instance%d", slot); name_arg = name; break;
    }
    switch (pick(r, 10)) {
    case 0: case 2: type = fmi2ModelExchange; valid = valid && MODEL_N_STATES > 0; break;
    case 1: type = (fmi2Type)7; valid = 0; break;
    default: break;
    }
    snprintf(guid_variant, sizeof guid_variant, "%s", MODEL_GUID);
    switch (pick(r, 10)) {
    case 0: guid = NULL; valid = 0; break;
    case 1: guid = ""; valid = 0; break;
    case 2: guid_variant[strlen(guid_variant) / 2] ^= 1; guid = guid_variant; valid = 0; break;
    case 3: guid_variant[strlen(guid_variant) - 1] = '\0'; guid = guid_variant; valid = 0; break;
    default: guid = MODEL_GUID; break;
    }
    switch (pick(r, 4)) {
    case 0: resources = NULL; break;
    case 1: resources = ""; break;
    default: resources = "file:///nonexistent/resources/"; break;
    }
    const fmi2Boolean visible = interesting_boolean(r), logging_on = interesting_boolean(r);
    s->env.slot = slot;
    snprintf(s->env.name, sizeof s->env.name, "%s", name_arg ? name_arg : "");
    s->env.name_known = 0; /* a refusal may name "" */
    /* a temporary on purpose: the FMU must copy what it keeps */
    fmi2CallbackFunctions functions = {logger, calloc, free, NULL, &s->env};
    const fmi2CallbackFunctions *functions_arg = &functions;
    switch (pick(r, 10)) {
    case 0: functions_arg = NULL; valid = 0; break;
    case 1: functions.logger = NULL; valid = 0; break; /* the standard requires a logger */
    case 2: functions.componentEnvironment = NULL; break;
    default: break;
    }
    tracef("fmi2Instantiate(slot %d, name %s, type %d, guid %s, resources %s, functions %s)\n", slot,
           name_arg ? "set" : "NULL", (int)type, guid ? guid : "NULL", resources ? resources : "NULL",
           functions_arg ? "set" : "NULL");
    s->c = fmi2Instantiate(name_arg, type, guid, resources, functions_arg, visible, logging_on);
    tracef("  -> %p\n", s->c);
    if (valid && !s->c) violation("fmi2Instantiate with valid arguments returned NULL");
    if (s->c && type == fmi2ModelExchange && MODEL_N_STATES == 0)
        violation("fmi2Instantiate(fmi2ModelExchange) of a model without states returned an instance");
    s->env.name_known = s->c != NULL;
    s->time_known = 0;
    s->tainted = 0;
    s->me = s->c && type == fmi2ModelExchange;
}

static void op_setup_experiment(Reader *r, Slot *s) {
    static const double TOLERANCES[] = {1e-6, 1e-10, 1e-3, 1e-16, 0.0, -1e-6, 1.0, 1e300};
    static const double STARTS[] = {0.0, 0.0, 0.0, 100.0, -1e9, 1e9, 1e300, -1e300};
    const fmi2Boolean tolerance_defined = interesting_boolean(r);
    double tolerance = TOLERANCES[pick(r, 8)];
    if (pick(r, 4) == 0) tolerance = interesting_real(r, NULL);
    double start = STARTS[pick(r, 8)];
    if (pick(r, 4) == 0) start = interesting_real(r, NULL);
    const fmi2Boolean stop_defined = interesting_boolean(r);
    double stop;
    switch (pick(r, 6)) {
    case 0: stop = start; break;
    case 1: stop = start - 1.0; break;
    case 2: stop = interesting_real(r, NULL); break;
    case 3: stop = start + 600.0; break;
    default: stop = start + 1e7; break;
    }
    tracef("fmi2SetupExperiment(tol %d %g, start %g, stop %d %g)\n", (int)tolerance_defined, tolerance, start,
           (int)stop_defined, stop);
    if (CALL(fmi2SetupExperiment, s->c, tolerance_defined, tolerance, start, stop_defined, stop) == fmi2OK) {
        s->time = start;
        s->time_known = 1;
    }
}

static void op_get(Reader *r, Slot *s, VariableType type, int is_string) {
    size_t nvr;
    fmi2ValueReference *vr = make_vrs(r, is_string ? -1 : (int)type, &nvr);
    const size_t element = is_string ? sizeof(fmi2String) : type == VT_REAL ? sizeof(fmi2Real)
                           : type == VT_INTEGER ? sizeof(fmi2Integer) : sizeof(fmi2Boolean);
    void *value = new_array(r, nvr, element, 1);
    fmi2Status status;
    tracef("%s(nvr %zu, vr %s, value %s)\n", op_name, nvr, vr ? "set" : "NULL", value ? "set" : "NULL");
    if (is_string) {
        status = CALL(fmi2GetString, s->c, vr, nvr, (fmi2String *)value);
        for (size_t i = 0; status == fmi2OK && value && i < nvr; i++) {
            const fmi2String text = ((fmi2String *)value)[i];
            if (!text) violation("fmi2GetString returned fmi2OK and a NULL string for vr %u", (unsigned)vr[i]);
            (void)strlen(text);
        }
    } else if (type == VT_REAL) {
        status = CALL(fmi2GetReal, s->c, vr, nvr, (fmi2Real *)value);
        if (s->tainted) tainted_call("fmi2GetReal", status);
        for (size_t i = 0; status == fmi2OK && vr && value && i < nvr; i++) {
            const VariableInfo *v = info_of(vr[i]);
            const double x = ((fmi2Real *)value)[i];
            if (!v) violation("fmi2GetReal returned fmi2OK for the unknown value reference %u", (unsigned)vr[i]);
            if (v->causality == CAUSALITY_OUTPUT && !isfinite(x))
                violation("fmi2GetReal returned fmi2OK and %s = %g, not finite", v->name, x);
        }
    } else if (type == VT_INTEGER) {
        status = CALL(fmi2GetInteger, s->c, vr, nvr, (fmi2Integer *)value);
    } else {
        status = CALL(fmi2GetBoolean, s->c, vr, nvr, (fmi2Boolean *)value);
    }
    for (size_t i = 0; status == fmi2OK && vr && i < nvr; i++)
        if (!is_string && (!info_of(vr[i]) || info_of(vr[i])->type != type))
            violation("%s returned fmi2OK for vr %u, which is not of its type", op_name, (unsigned)vr[i]);
    free(vr);
    free(value);
}

static const char *const STRING_CHOICES[] = {"", "x", "0", NULL, "a string with %s %n ## and more"};

static void op_set(Reader *r, Slot *s, VariableType type, int is_string) {
    size_t nvr;
    fmi2ValueReference *vr = make_vrs(r, is_string ? -1 : (int)type, &nvr);
    const size_t element = is_string ? sizeof(fmi2String) : type == VT_REAL ? sizeof(fmi2Real)
                           : type == VT_INTEGER ? sizeof(fmi2Integer) : sizeof(fmi2Boolean);
    void *value = new_array(r, nvr, element, 1);
    for (size_t i = 0; value && i < nvr; i++) {
        const VariableInfo *v = vr ? info_of(vr[i]) : NULL;
        if (is_string)
            ((fmi2String *)value)[i] = STRING_CHOICES[pick(r, sizeof STRING_CHOICES / sizeof STRING_CHOICES[0])];
        else if (type == VT_REAL)
            ((fmi2Real *)value)[i] = interesting_real(r, v);
        else if (type == VT_INTEGER)
            ((fmi2Integer *)value)[i] = interesting_integer(r, v);
        else
            ((fmi2Boolean *)value)[i] = interesting_boolean(r);
    }
    tracef("%s(nvr %zu, vr %s, value %s)", op_name, nvr, vr ? "set" : "NULL", value ? "set" : "NULL");
    for (size_t i = 0; trace && vr && value && i < nvr && i < 8; i++) {
        if (type == VT_REAL && !is_string) tracef(" [%u]=%g", (unsigned)vr[i], ((fmi2Real *)value)[i]);
        else if (!is_string) tracef(" [%u]=%d", (unsigned)vr[i], ((int *)value)[i]);
    }
    tracef("\n");
    if (is_string) CALL(fmi2SetString, s->c, vr, nvr, (const fmi2String *)value);
    else if (type == VT_REAL) CALL(fmi2SetReal, s->c, vr, nvr, (const fmi2Real *)value);
    else if (type == VT_INTEGER) CALL(fmi2SetInteger, s->c, vr, nvr, (const fmi2Integer *)value);
    else CALL(fmi2SetBoolean, s->c, vr, nvr, (const fmi2Boolean *)value);
    free(vr);
    free(value);
}

static void op_get_fmu_state(Reader *r, Slot *s, int slot) {
    const unsigned how = pick(r, 5);
    if (how == 0) {
        tracef("fmi2GetFMUstate(slot %d, NULL)\n", slot);
        CALL(fmi2GetFMUstate, s->c, NULL);
        return;
    }
    StateEntry *e = how == 1 ? pick_own_state(r, slot) : NULL;
    if (e) { /* overwrite a state of this instance */
        tracef("fmi2GetFMUstate(slot %d, &state %d)\n", slot, (int)(e - states));
        if (CALL(fmi2GetFMUstate, s->c, &e->state) == fmi2OK) {
            if (!e->state) violation("fmi2GetFMUstate returned fmi2OK and *FMUstate = NULL");
            e->time = s->time;
            e->time_known = s->time_known;
            e->tainted = s->tainted;
        }
        return;
    }
    fmi2FMUstate state = NULL;
    tracef("fmi2GetFMUstate(slot %d, &NULL)\n", slot);
    if (CALL(fmi2GetFMUstate, s->c, &state) == fmi2OK) {
        if (!state) violation("fmi2GetFMUstate returned fmi2OK and *FMUstate = NULL");
        keep_state(slot, state, s->time, s->time_known, s->tainted);
    }
}

static void op_set_fmu_state(Reader *r, Slot *s, int slot) {
    StateEntry *e = pick_own_state(r, slot);
    tracef("fmi2SetFMUstate(slot %d, %s %d)\n", slot, e ? "state" : "NULL", e ? (int)(e - states) : -1);
    if (CALL(fmi2SetFMUstate, s->c, e ? e->state : NULL) == fmi2OK && e) {
        s->time = e->time;
        s->time_known = e->time_known;
        s->tainted = e->tainted;
    }
}

static void op_free_fmu_state(Reader *r, Slot *s, int slot) {
    const unsigned how = pick(r, 4);
    if (how == 0) {
        tracef("fmi2FreeFMUstate(slot %d, NULL)\n", slot);
        CALL(fmi2FreeFMUstate, s->c, NULL);
        return;
    }
    StateEntry *e = pick_own_state(r, slot);
    if (!e) {
        fmi2FMUstate none = NULL;
        tracef("fmi2FreeFMUstate(slot %d, &NULL)\n", slot);
        if (CALL(fmi2FreeFMUstate, s->c, &none) == fmi2OK && none)
            violation("fmi2FreeFMUstate(&NULL) returned fmi2OK and set *FMUstate");
        return;
    }
    tracef("fmi2FreeFMUstate(slot %d, &state %d)\n", slot, (int)(e - states));
    if (CALL(fmi2FreeFMUstate, s->c, &e->state) == fmi2OK && e->state)
        violation("fmi2FreeFMUstate returned fmi2OK but left *FMUstate non-NULL");
}

static void op_serialized_size(Reader *r, Slot *s, int slot) {
    StateEntry *e = pick_own_state(r, slot);
    size_t size = 12345;
    const int size_null = pick(r, 8) == 0;
    tracef("fmi2SerializedFMUstateSize(slot %d, %s, %s)\n", slot, e ? "state" : "NULL", size_null ? "NULL" : "&size");
    if (CALL(fmi2SerializedFMUstateSize, s->c, e ? e->state : NULL, size_null ? NULL : &size) == fmi2OK &&
        !size_null && (size == 0 || size > ((size_t)1 << 30)))
        violation("fmi2SerializedFMUstateSize returned fmi2OK and size %zu", size);
}

static void op_serialize(Reader *r, Slot *s, int slot) {
    StateEntry *e = pick_own_state(r, slot);
    size_t needed = 0;
    if (e && CALL(fmi2SerializedFMUstateSize, s->c, e->state, &needed) != fmi2OK) needed = 0;
    size_t size;
    switch (pick(r, 8)) {
    case 0: size = 0; break;
    case 1: size = needed > 0 ? needed - 1 : 0; break;
    case 2: size = needed + 1 + pick(r, 64); break;
    case 3: size = 1 + next_u16(r); break;
    default: size = needed; break;
    }
    /* the buffer has exactly the size claimed, so any overrun is the FMU's */
    fmi2Byte *buffer = (fmi2Byte *)new_array(r, size, 1, 1);
    tracef("fmi2SerializeFMUstate(slot %d, %s, buffer %s, size %zu; needed %zu)\n", slot, e ? "state" : "NULL",
           buffer ? "set" : "NULL", size, needed);
    if (CALL(fmi2SerializeFMUstate, s->c, e ? e->state : NULL, buffer, size) == fmi2OK && e && buffer &&
        needed > 0 && size >= needed) {
        keep_blob(buffer, needed, e->time, e->time_known, e->tainted);
        /* round trip: the bytes just written must deserialize again */
        fmi2FMUstate copy = NULL;
        if (CALL(fmi2DeSerializeFMUstate, s->c, buffer, needed, &copy) != fmi2OK)
            violation("fmi2DeSerializeFMUstate refused the %zu bytes fmi2SerializeFMUstate wrote", needed);
        if (!copy) violation("fmi2DeSerializeFMUstate returned fmi2OK and *FMUstate = NULL");
        keep_state(slot, copy, e->time, e->time_known, e->tainted);
    }
    free(buffer);
}

/* Whether the aligned word at bytes[at] looks like a number of the model (not a pointer,
 * flag or padding): the likeliest place for a corrupted value to matter. */
static int looks_like_real(const fmi2Byte *bytes, size_t at) {
    double x;
    memcpy(&x, bytes + at, sizeof x);
    return isfinite(x) && fabs(x) >= 1e-30 && fabs(x) <= 1e30;
}

/* Overwrites parts of a serialized state: numbers, doubles and ints at aligned offsets,
 * bytes. */
static void patch(Reader *r, fmi2Byte *bytes, size_t size) {
    const unsigned n = 1 + pick(r, 4);
    for (unsigned k = 0; k < n && size > 0; k++) {
        const size_t offset = next_u16(r) % size;
        switch (pick(r, 6)) {
        case 0: {
            const size_t at = offset & ~(size_t)7;
            const double x = interesting_real(r, NULL);
            if (at + sizeof x <= size) memcpy(bytes + at, &x, sizeof x);
            break;
        }
        case 1: {
            const size_t at = offset & ~(size_t)3;
            const fmi2Integer x = interesting_integer(r, NULL);
            if (at + sizeof x <= size) memcpy(bytes + at, &x, sizeof x);
            break;
        }
        case 2: bytes[offset] ^= (fmi2Byte)(1u << pick(r, 8)); break;
        case 3: { /* counters and sizes */
            static const int64_t WIDE[] = {INT64_MAX, INT64_MIN, -1, 0, 1, (int64_t)1 << 31, (int64_t)1 << 32,
                                           INT64_MAX - 1};
            const size_t at = offset & ~(size_t)7;
            const int64_t x = WIDE[pick(r, sizeof WIDE / sizeof WIDE[0])];
            if (at + sizeof x <= size) memcpy(bytes + at, &x, sizeof x);
            break;
        }
        case 4: { /* the (offset mod count)-th word that holds a plausible real number */
            size_t count = 0;
            for (size_t at = 0; at + 8 <= size; at += 8) count += (size_t)looks_like_real(bytes, at);
            size_t wanted = count > 0 ? offset % count : 0;
            for (size_t at = 0; count > 0 && at + 8 <= size; at += 8) {
                if (!looks_like_real(bytes, at)) continue;
                if (wanted-- == 0) { /* half the time NaN or +-Inf: what a reader must reject */
                    static const double NON_FINITE[] = {NAN_D, INF_D, -INF_D, -NAN_D};
                    const unsigned choice = pick(r, 8);
                    const double x = choice < 4 ? NON_FINITE[choice] : interesting_real(r, NULL);
                    memcpy(bytes + at, &x, sizeof x);
                    break;
                }
            }
            break;
        }
        default: bytes[offset] = (fmi2Byte)next_byte(r); break;
        }
    }
}

static void op_deserialize(Reader *r, Slot *s, int slot) {
    Blob *b = &blobs[pick(r, N_BLOBS)];
    fmi2Byte *bytes = NULL;
    size_t allocated = 0, size = 0;
    int time_known = 0, tainted = 1;
    double time = 0.0;
    const unsigned source = pick(r, 6);
    if (source <= 2 && b->bytes) { /* as serialized (0, 1) or patched (2) */
        allocated = b->size;
        bytes = (fmi2Byte *)malloc(allocated > 0 ? allocated : 1);
        if (bytes) memcpy(bytes, b->bytes, allocated);
        if (bytes && source == 2) patch(r, bytes, allocated);
        time = b->time;
        time_known = source != 2 && b->time_known;
        tainted = source == 2 || b->tainted;
    } else if (source <= 4) { /* garbage from the input */
        allocated = next_u16(r) % 4096;
        bytes = (fmi2Byte *)malloc(allocated > 0 ? allocated : 1);
        for (size_t i = 0; bytes && i < allocated; i++) bytes[i] = (fmi2Byte)next_byte(r);
    } /* else NULL */
    switch (pick(r, 6)) {
    case 0: size = 0; break;
    case 1: size = allocated > 0 ? allocated - 1 : 0; break;
    case 2: size = allocated > 0 ? next_u16(r) % allocated : 0; break;
    default: size = allocated; break; /* never more than was allocated */
    }
    StateEntry *e = pick(r, 3) == 0 ? pick_own_state(r, slot) : NULL;
    const int out_null = pick(r, 10) == 0;
    fmi2FMUstate fresh = NULL;
    tracef("fmi2DeSerializeFMUstate(slot %d, bytes %s (source %u), size %zu of %zu, %s)\n", slot,
           bytes ? "set" : "NULL", source, size, allocated, out_null ? "NULL" : e ? "&state" : "&NULL");
    const fmi2Status status =
        CALL(fmi2DeSerializeFMUstate, s->c, bytes, size, out_null ? NULL : e ? &e->state : &fresh);
    if (status == fmi2OK && !out_null) {
        if (e) {
            if (!e->state) violation("fmi2DeSerializeFMUstate returned fmi2OK and *FMUstate = NULL");
            e->time = time;
            e->time_known = time_known;
            e->tainted = tainted;
        } else {
            if (!fresh) violation("fmi2DeSerializeFMUstate returned fmi2OK and *FMUstate = NULL");
            keep_state(slot, fresh, time, time_known, tainted);
        }
    }
    free(bytes);
}

static void op_directional_derivative(Reader *r, Slot *s) {
    size_t n_unknown, n_known;
    fmi2ValueReference *unknown = make_vrs(r, VT_REAL, &n_unknown);
    fmi2ValueReference *known = make_vrs(r, VT_REAL, &n_known);
    fmi2Real *dv_known = (fmi2Real *)new_array(r, n_known, sizeof *dv_known, 1);
    fmi2Real *dv_unknown = (fmi2Real *)new_array(r, n_unknown, sizeof *dv_unknown, 1);
    for (size_t i = 0; dv_known && i < n_known; i++) dv_known[i] = interesting_real(r, NULL);
    tracef("fmi2GetDirectionalDerivative(nUnknown %zu, nKnown %zu)\n", n_unknown, n_known);
    CALL(fmi2GetDirectionalDerivative, s->c, unknown, n_unknown, known, n_known, dv_known, dv_unknown);
    free(unknown);
    free(known);
    free(dv_known);
    free(dv_unknown);
}

static void op_real_derivatives(Reader *r, Slot *s, int set) {
    static const fmi2Integer ORDERS[] = {1, 1, 0, 2, -1, INT_MAX, INT_MIN};
    size_t nvr;
    fmi2ValueReference *vr = make_vrs(r, VT_REAL, &nvr);
    fmi2Integer *order = (fmi2Integer *)new_array(r, nvr, sizeof *order, 1);
    fmi2Real *value = (fmi2Real *)new_array(r, nvr, sizeof *value, 1);
    for (size_t i = 0; order && i < nvr; i++) order[i] = ORDERS[pick(r, sizeof ORDERS / sizeof ORDERS[0])];
    for (size_t i = 0; set && value && i < nvr; i++) value[i] = interesting_real(r, NULL);
    tracef("%s(nvr %zu)\n", op_name, nvr);
    if (set) CALL(fmi2SetRealInputDerivatives, s->c, vr, nvr, order, value);
    else CALL(fmi2GetRealOutputDerivatives, s->c, vr, nvr, order, value);
    free(vr);
    free(order);
    free(value);
}

static const double STEP_SIZES[] = {0.0, -1.0, NAN_D, 1e-300, 60.0, 3600.0, 1e300};

static fmi2Status do_step(Slot *s, double t, double h, int t_is_current, fmi2Boolean no_set_prior) {
    tracef("fmi2DoStep(t %.17g%s, h %g)\n", t, t_is_current ? " (current)" : "", h);
    const fmi2Status status = CALL(fmi2DoStep, s->c, t, h, no_set_prior);
    if (s->tainted) tainted_call("fmi2DoStep", status);
    if (status == fmi2OK || status == fmi2Warning) {
        s->time = s->time + h;
        s->time_known = t_is_current && s->time_known && isfinite(s->time);
    } else {
        s->time_known = 0; /* ask the FMU next time */
    }
    return status;
}

static void op_do_step(Reader *r, Slot *s) {
    const double now = current_time(s);
    const int known = s->time_known;
    double t = now;
    int is_current = known;
    switch (pick(r, 10)) {
    case 0: t = now + 1.0; is_current = 0; break;
    case 1: t = nextafter(now, INF_D); is_current = 0; break;
    case 2: t = NAN_D; is_current = 0; break;
    case 3: t = interesting_real(r, NULL); is_current = 0; break;
    default: break;
    }
    double h = STEP_SIZES[pick(r, sizeof STEP_SIZES / sizeof STEP_SIZES[0])];
    if (pick(r, 8) == 0) h = interesting_real(r, NULL);
    do_step(s, t, h, is_current, interesting_boolean(r));
}

static void op_status(Reader *r, Slot *s, int op) {
    static const int KINDS[] = {fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated,
                                fmi2LastSuccessfulTime, fmi2Terminated, -1, 99};
    const fmi2StatusKind kind = (fmi2StatusKind)KINDS[pick(r, sizeof KINDS / sizeof KINDS[0])];
    const int null_value = pick(r, 6) == 0;
    tracef("%s(kind %d, %s)\n", op_name, (int)kind, null_value ? "NULL" : "&value");
    fmi2Status status;
    switch (op) {
    case OP_GET_STATUS: {
        fmi2Status value = fmi2OK;
        status = CALL(fmi2GetStatus, s->c, kind, null_value ? NULL : &value);
        if (status == fmi2OK && !null_value && ((int)value < 0 || (int)value > 4))
            violation("fmi2GetStatus returned fmi2OK and the status value %d", (int)value);
        break;
    }
    case OP_GET_REAL_STATUS: {
        fmi2Real value = 0.0;
        status = CALL(fmi2GetRealStatus, s->c, kind, null_value ? NULL : &value);
        if (status == fmi2OK && !null_value && !isfinite(value))
            violation("fmi2GetRealStatus returned fmi2OK and %g", value);
        break;
    }
    case OP_GET_INTEGER_STATUS: {
        fmi2Integer value = 0;
        CALL(fmi2GetIntegerStatus, s->c, kind, null_value ? NULL : &value);
        break;
    }
    case OP_GET_BOOLEAN_STATUS: {
        fmi2Boolean value = fmi2False;
        CALL(fmi2GetBooleanStatus, s->c, kind, null_value ? NULL : &value);
        break;
    }
    default: {
        fmi2String value = NULL;
        status = CALL(fmi2GetStringStatus, s->c, kind, null_value ? NULL : &value);
        if (status == fmi2OK && !null_value) {
            if (!value) violation("fmi2GetStringStatus returned fmi2OK and a NULL string");
            (void)strlen(value);
        }
        break;
    }
    }
}

static void op_start(Reader *r, Slot *s) {
    const double start = pick(r, 4) == 0 ? 1000.0 : 0.0;
    tracef("start: fmi2SetupExperiment(start %g), fmi2EnterInitializationMode, fmi2ExitInitializationMode\n", start);
    if (CALL(fmi2SetupExperiment, s->c, fmi2False, 0.0, start, fmi2False, 0.0) == fmi2OK) {
        s->time = start;
        s->time_known = 1;
    }
#if defined(VR_base) && defined(VR_f_x)
    if (pick(r, 2)) { /* the moving base (moving-base.md): the vertical along f_x, f_y, f_z */
        const fmi2ValueReference base = VR_base;
        const fmi2Integer moving = 1;
        tracef("  base = moving\n");
        CALL(fmi2SetInteger, s->c, &base, 1, &moving);
#ifdef COMPENSATIONMETHOD_NUMERICAL
        if (pick(r, 2)) { /* the compensator's method that integrates f with its derivatives */
            const fmi2ValueReference method = VR_method;
            const fmi2Integer numerical = COMPENSATIONMETHOD_NUMERICAL;
            tracef("  method = numerical\n");
            CALL(fmi2SetInteger, s->c, &method, 1, &numerical);
        }
#endif
    }
#endif
    CALL(fmi2EnterInitializationMode, s->c);
    CALL(fmi2ExitInitializationMode, s->c);
}

#ifdef VR_f_x
/* A specific force near g in a random direction, or any value, with derivatives of orders 1
 * and 2 that are plausible (a vehicle) or interesting (any double, a force through zero). */
static void set_moving_force(Reader *r, Slot *s) {
    static const fmi2ValueReference F[3] = {VR_f_x, VR_f_y, VR_f_z};
    static const double SCALE[] = {1e-3, 0.3, 1.0, 30.0};
    fmi2Real f[3], d[6];
    fmi2ValueReference vr[6];
    fmi2Integer order[6];
    for (int i = 0; i < 3; i++)
        f[i] = pick(r, 4) ? 9.8 * ((double)pick(r, 21) - 10.0) / 10.0 : interesting_real(r, NULL);
    const size_t n = pick(r, 7);
    for (size_t i = 0; i < n; i++) {
        vr[i] = F[i % 3];
        order[i] = 1 + (fmi2Integer)(i / 3);
        d[i] = pick(r, 4) ? SCALE[pick(r, 4)] * ((double)pick(r, 21) - 10.0) / 10.0 : interesting_real(r, NULL);
    }
    tracef("  f = (%g, %g, %g), %zu derivatives\n", f[0], f[1], f[2], n);
    CALL(fmi2SetReal, s->c, F, 3, f);
    if (n > 0) CALL(fmi2SetRealInputDerivatives, s->c, vr, n, order, d);
#ifdef VR_nav_latitude
    if (pick(r, 2)) { /* the position's rates (rad/s, rad/s^2), plausible or interesting */
        static const fmi2ValueReference NAV[4] = {VR_nav_latitude, VR_nav_longitude, VR_nav_latitude,
                                                  VR_nav_longitude};
        static const fmi2Integer NAV_ORDER[4] = {1, 1, 2, 2};
        fmi2Real rate[4];
        for (int i = 0; i < 4; i++)
            rate[i] = pick(r, 4) ? 1e-5 * ((double)pick(r, 21) - 10.0) / (i < 2 ? 10.0 : 1e4) : interesting_real(r, NULL);
        tracef("  nav rates (%g, %g), (%g, %g)\n", rate[0], rate[1], rate[2], rate[3]);
        CALL(fmi2SetRealInputDerivatives, s->c, NAV, 4, NAV_ORDER, rate);
    }
#endif
}
#endif

static void op_steps(Reader *r, Slot *s) {
    static const double H[] = {60.0, 600.0, 3600.0, 1e-3, 0.5, 86400.0};
    const unsigned n = 1 + pick(r, 8);
    const double h = H[pick(r, sizeof H / sizeof H[0])];
    for (unsigned k = 0; k < n; k++) {
        const double t = current_time(s);
#ifdef VR_f_x
        if (pick(r, 2)) set_moving_force(r, s);
#endif
        if (do_step(s, t, h, s->time_known, fmi2True) > fmi2Warning) break;
    }
}

/* ---- Model Exchange ----------------------------------------------------------------------- */

static void op_me_array(Reader *r, Slot *s, unsigned op) {
    static const size_t COUNTS[] = {MODEL_N_STATES, MODEL_N_STATES, 0, 1, MODEL_N_STATES + 1, 1000};
    const size_t n = COUNTS[pick(r, sizeof COUNTS / sizeof COUNTS[0])];
    /* never shorter than n claims, but NULL sometimes */
    fmi2Real *x = (fmi2Real *)new_array(r, n, sizeof *x, 1);
    fmi2Status status;
    tracef("%s(n %zu, %s)\n", op_name, n, x ? "array" : "NULL");
    switch (op) {
    case OP_SET_CONTINUOUS_STATES:
        for (size_t i = 0; x && i < n; i++) x[i] = pick(r, 2) ? interesting_real(r, NULL) : 0.5 - 0.25 * (double)i;
        CALL(fmi2SetContinuousStates, s->c, x, n);
        break;
    case OP_GET_DERIVATIVES: CALL(fmi2GetDerivatives, s->c, x, n); break;
    case OP_GET_EVENT_INDICATORS: CALL(fmi2GetEventIndicators, s->c, x, n); break;
    case OP_GET_CONTINUOUS_STATES: CALL(fmi2GetContinuousStates, s->c, x, n); break;
    default:
        status = CALL(fmi2GetNominalsOfContinuousStates, s->c, x, n);
        for (size_t i = 0; status == fmi2OK && x && i < n; i++)
            if (!(x[i] > 0 && isfinite(x[i]))) violation("a nominal is %g, not finite and > 0", x[i]);
        break;
    }
    free(x);
}

static void op_me_start(Reader *r, Slot *s) {
    op_start(r, s);
    fmi2EventInfo info;
    tracef("  then fmi2NewDiscreteStates, fmi2EnterContinuousTimeMode\n");
    CALL(fmi2NewDiscreteStates, s->c, &info);
    CALL(fmi2EnterContinuousTimeMode, s->c);
}

static void op_me_steps(Reader *r, Slot *s) {
    static const double H[] = {60.0, 600.0, 3600.0, 1e-3, 0.5, 86400.0};
    const unsigned n = 1 + pick(r, 8);
    const double h = H[pick(r, sizeof H / sizeof H[0])];
    tracef("%u Euler steps of %g s\n", n, h);
    for (unsigned k = 0; k < n; k++) {
        const double t = current_time(s);
        if (euler_step(s->c, t, h) > fmi2Warning) break;
        s->time = t + h;
    }
}

static void run_me_op(Reader *r, unsigned op, Slot *s) {
    switch (op) {
    case OP_ENTER_EVENT_MODE: tracef("%s\n", op_name); CALL(fmi2EnterEventMode, s->c); break;
    case OP_NEW_DISCRETE_STATES: {
        fmi2EventInfo info;
        const int null_info = pick(r, 6) == 0;
        tracef("%s(%s)\n", op_name, null_info ? "NULL" : "&info");
        CALL(fmi2NewDiscreteStates, s->c, null_info ? NULL : &info);
        break;
    }
    case OP_ENTER_CONTINUOUS_TIME_MODE: tracef("%s\n", op_name); CALL(fmi2EnterContinuousTimeMode, s->c); break;
    case OP_COMPLETED_INTEGRATOR_STEP: {
        fmi2Boolean enter_event = fmi2False, terminate = fmi2False;
        const unsigned nulls = pick(r, 8);
        tracef("%s(nulls %u)\n", op_name, nulls);
        CALL(fmi2CompletedIntegratorStep, s->c, interesting_boolean(r), nulls == 0 ? NULL : &enter_event,
             nulls == 1 ? NULL : &terminate);
        break;
    }
    case OP_SET_TIME: {
        const double t = pick(r, 2) ? current_time(s) + 60.0 * pick(r, 100) : interesting_real(r, NULL);
        tracef("%s(%g)\n", op_name, t);
        if (CALL(fmi2SetTime, s->c, t) == fmi2OK) {
            s->time = t;
            s->time_known = 1;
        }
        break;
    }
    case OP_ME_START: op_me_start(r, s); break;
    case OP_ME_STEPS: op_me_steps(r, s); break;
    default: op_me_array(r, s, op); break;
    }
}

static void run_op(Reader *r, unsigned op, int slot) {
    Slot *s = &slots[slot];
    op_name = OP_NAMES[op];
    switch (op) {
    case OP_GET_TYPES_PLATFORM: {
        const char *text = fmi2GetTypesPlatform();
        if (!text || strcmp(text, fmi2TypesPlatform) != 0) violation("fmi2GetTypesPlatform is not \"%s\"", fmi2TypesPlatform);
        break;
    }
    case OP_GET_VERSION: {
        const char *text = fmi2GetVersion();
        if (!text || strcmp(text, fmi2Version) != 0) violation("fmi2GetVersion is not \"%s\"", fmi2Version);
        break;
    }
    case OP_SET_DEBUG_LOGGING: op_set_debug_logging(r, s); break;
    case OP_INSTANTIATE: op_instantiate(r, s, slot); break;
    case OP_FREE_INSTANCE: op_free_instance(s, slot); break;
    case OP_SETUP_EXPERIMENT: op_setup_experiment(r, s); break;
    case OP_ENTER_INITIALIZATION_MODE: tracef("%s\n", op_name); CALL(fmi2EnterInitializationMode, s->c); break;
    case OP_EXIT_INITIALIZATION_MODE: tracef("%s\n", op_name); CALL(fmi2ExitInitializationMode, s->c); break;
    case OP_TERMINATE: tracef("%s\n", op_name); CALL(fmi2Terminate, s->c); break;
    case OP_RESET:
        tracef("%s(slot %d)\n", op_name, slot);
        if (CALL(fmi2Reset, s->c) == fmi2OK) {
            if (!s->c) violation("fmi2Reset(NULL) returned fmi2OK");
            standard_run(s);
        }
        break;
    case OP_GET_REAL: op_get(r, s, VT_REAL, 0); break;
    case OP_GET_INTEGER: op_get(r, s, VT_INTEGER, 0); break;
    case OP_GET_BOOLEAN: op_get(r, s, VT_BOOLEAN, 0); break;
    case OP_GET_STRING: op_get(r, s, VT_REAL, 1); break;
    case OP_SET_REAL: op_set(r, s, VT_REAL, 0); break;
    case OP_SET_INTEGER: op_set(r, s, VT_INTEGER, 0); break;
    case OP_SET_BOOLEAN: op_set(r, s, VT_BOOLEAN, 0); break;
    case OP_SET_STRING: op_set(r, s, VT_REAL, 1); break;
    case OP_GET_FMU_STATE: op_get_fmu_state(r, s, slot); break;
    case OP_SET_FMU_STATE: op_set_fmu_state(r, s, slot); break;
    case OP_FREE_FMU_STATE: op_free_fmu_state(r, s, slot); break;
    case OP_SERIALIZED_FMU_STATE_SIZE: op_serialized_size(r, s, slot); break;
    case OP_SERIALIZE_FMU_STATE: op_serialize(r, s, slot); break;
    case OP_DESERIALIZE_FMU_STATE: op_deserialize(r, s, slot); break;
    case OP_GET_DIRECTIONAL_DERIVATIVE: op_directional_derivative(r, s); break;
    case OP_SET_REAL_INPUT_DERIVATIVES: op_real_derivatives(r, s, 1); break;
    case OP_GET_REAL_OUTPUT_DERIVATIVES: op_real_derivatives(r, s, 0); break;
    case OP_DO_STEP: op_do_step(r, s); break;
    case OP_CANCEL_STEP: tracef("%s\n", op_name); CALL(fmi2CancelStep, s->c); break;
    case OP_GET_STATUS: case OP_GET_REAL_STATUS: case OP_GET_INTEGER_STATUS: case OP_GET_BOOLEAN_STATUS:
    case OP_GET_STRING_STATUS: op_status(r, s, (int)op); break;
    case OP_START: op_start(r, s); break;
    case OP_STEPS: op_steps(r, s); break;
    default: run_me_op(r, op, s); break;
    }
}

static void prelude_instance(int slot, unsigned start, int me) {
    Slot *s = &slots[slot];
    const fmi2CallbackFunctions functions = {logger, calloc, free, NULL, &s->env};
    char name[32];
    snprintf(name, sizeof name, "instance%d", slot);
    s->env.slot = slot;
    snprintf(s->env.name, sizeof s->env.name, "%s", name);
    tracef("fmi2Instantiate(%s)\n", name);
    s->me = me && MODEL_N_STATES > 0;
    s->c = fmi2Instantiate(name, s->me ? fmi2ModelExchange : fmi2CoSimulation, MODEL_GUID, NULL, &functions,
                           fmi2False, fmi2False);
    if (!s->c) violation("fmi2Instantiate with valid arguments returned NULL");
    s->env.name_known = 1;
    if (!start) return;
    tracef("  then fmi2SetupExperiment(0), fmi2EnterInitializationMode, fmi2ExitInitializationMode\n");
    if (CALL(fmi2SetupExperiment, s->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK) {
        s->time = 0.0;
        s->time_known = 1;
    }
    CALL(fmi2EnterInitializationMode, s->c);
    CALL(fmi2ExitInitializationMode, s->c);
}

static void cleanup(void) {
    op_name = "cleanup";
    for (int i = 0; i < N_STATES; i++) release_state(&states[i]);
    for (int k = 0; k < N_SLOTS; k++) {
        if (slots[k].c) {
            tracef("fmi2FreeInstance(slot %d) [cleanup]\n", k);
            fmi2FreeInstance(slots[k].c);
        }
        slots[k].c = NULL;
    }
    for (int i = 0; i < N_BLOBS; i++) {
        free(blobs[i].bytes);
        blobs[i].bytes = NULL;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Reader r = {data, size, 0};
    prepare_table();
    memset(slots, 0, sizeof slots);
    memset(states, 0, sizeof states);
    memset(blobs, 0, sizeof blobs);
    tracef("--- input of %zu bytes\n", size);
    /* prelude: instances created (and initialized) with valid arguments before the program */
    const unsigned prelude = next_byte(&r);
    op_index = -1;
    for (int k = 0; k < (int)(prelude % (N_SLOTS + 1)); k++) {
        tracef("prelude slot %d: ", k);
        op_name = "prelude";
        prelude_instance(k, (prelude >> (2 + k)) & 1u, (int)((prelude >> (5 + k)) & 1u));
    }
    for (op_index = 0; op_index < MAX_OPS && !exhausted(&r); op_index++) {
        const unsigned op = pick(&r, N_OPS);
        const int slot = (int)pick(&r, N_SLOTS);
        tracef("#%ld slot %d: ", op_index, slot);
        run_op(&r, op, slot);
    }
    cleanup();
    return 0;
}

/* ---- standalone driver -------------------------------------------------------------------- */

#ifdef FUZZ_STANDALONE

/* with AddressSanitizer, its death callback saves the input of a sanitizer report */
#if defined(__SANITIZE_ADDRESS__)
#define FUZZ_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define FUZZ_ASAN 1
#endif
#endif
#if defined(FUZZ_ASAN) && defined(__has_include)
#if __has_include(<sanitizer/common_interface_defs.h>)
#include <sanitizer/common_interface_defs.h>
#define HAVE_DEATH_CALLBACK 1
#endif
#endif

#include <signal.h>
#include <unistd.h>

#define MAX_INPUT_SIZE 2048

static uint64_t rng_state;
static unsigned long long run_seed;
static long run_index = -1;
static uint8_t input[MAX_INPUT_SIZE];
static size_t input_size;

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

#ifdef HAVE_DEATH_CALLBACK
static void on_death(void) { save_crash_input(); }
#endif

static void on_abort(int signal_number) {
    (void)signal_number;
    save_crash_input();
}

static unsigned timeout_seconds = 30;

/* like libFuzzer's -timeout: a sequence that runs too long is a crash (a hang) */
static void on_alarm(int signal_number) {
    (void)signal_number;
    fprintf(stderr, "\nTIMEOUT: sequence %ld ran longer than %u s\n", run_index, timeout_seconds);
    save_crash_input();
    signal(SIGABRT, SIG_DFL);
    abort();
}

static int replay(int n, char **paths) {
    for (int i = 0; i < n; i++) {
        FILE *file = fopen(paths[i], "rb");
        if (!file) {
            fprintf(stderr, "cannot open %s\n", paths[i]);
            return 2;
        }
        static uint8_t buffer[1 << 20];
        const size_t size = fread(buffer, 1, sizeof buffer, file);
        fclose(file);
        fprintf(stderr, "running %s (%zu bytes)\n", paths[i], size);
        LLVMFuzzerTestOneInput(buffer, size);
    }
    printf("%d sequences, 0 crashes\n", n);
    return 0;
}

int main(int argc, char **argv) {
    char *end = NULL;
    if (argc > 1) {
        (void)strtol(argv[1], &end, 10);
        if (*end != '\0') return replay(argc - 1, argv + 1);
    }
    const long n = argc > 1 ? strtol(argv[1], NULL, 10) : 1000;
    run_seed = argc > 2 ? strtoull(argv[2], NULL, 10) : 1;
    if (argc > 3) timeout_seconds = (unsigned)strtoul(argv[3], NULL, 10);
    rng_state = run_seed * 0x9E3779B97F4A7C15ULL + 0x2545F4914F6CDD1DULL;
    if (rng_state == 0) rng_state = 1;
#ifdef HAVE_DEATH_CALLBACK
    __sanitizer_set_death_callback(on_death);
#endif
    signal(SIGABRT, on_abort);
    signal(SIGALRM, on_alarm);
    for (run_index = 0; run_index < n; run_index++) {
        /* mostly short programs, sometimes long ones */
        const uint64_t shape = xorshift64();
        input_size = 1 + (size_t)(shape % ((shape >> 32) % 4 == 0 ? MAX_INPUT_SIZE : 256));
        for (size_t i = 0; i < input_size; i += 8) {
            const uint64_t word = xorshift64();
            for (size_t j = 0; j < 8 && i + j < input_size; j++) input[i + j] = (uint8_t)(word >> (8 * j));
        }
        alarm(timeout_seconds); /* 0: none */
        LLVMFuzzerTestOneInput(input, input_size);
        alarm(0);
    }
    run_index = -1;
    printf("%ld sequences, 0 crashes\n", n);
    return 0;
}

#endif /* FUZZ_STANDALONE */
