/*
 * Generic FMI 2.0 Co-Simulation layer: instance lifecycle, the calling-sequence
 * state machine of the standard, logging, get/set by value reference against the
 * generated variable table, and FMU state. It knows no model equations; a model
 * plugs in through fmu_model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

/* ---- calling-sequence state machine (FMI 2.0.4, sections 4.2.4 and 3.2.3) ------- */

typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INITIALIZATION = 1 << 1,
    MODE_STEP_COMPLETE = 1 << 2,
    MODE_STEP_IN_PROGRESS = 1 << 3,
    MODE_STEP_FAILED = 1 << 4,
    MODE_STEP_CANCELED = 1 << 5,
    MODE_TERMINATED = 1 << 6,
    MODE_ERROR = 1 << 7,
    MODE_FATAL = 1 << 8,
    MODE_EVENT = 1 << 9,          /* Model Exchange */
    MODE_CONTINUOUS_TIME = 1 << 10 /* Model Exchange */
} Mode;

/* Not modes: a function of one interface type only (fmi2_model_exchange.h) */
#define CS_ONLY (1 << 16)
#define ME_ONLY (1 << 17)

#define ME_MODES (MODE_EVENT | MODE_CONTINUOUS_TIME)
#define ALIVE (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE | MODE_STEP_FAILED | \
               MODE_STEP_CANCELED | MODE_TERMINATED | MODE_ERROR | ME_MODES)
#define READABLE (MODE_INITIALIZATION | MODE_STEP_COMPLETE | MODE_STEP_FAILED | \
                  MODE_STEP_CANCELED | MODE_TERMINATED | MODE_ERROR | ME_MODES)

#define ALLOWED_SetDebugLogging (ALIVE | MODE_STEP_IN_PROGRESS)
#define ALLOWED_FreeInstance ALIVE
#define ALLOWED_SetupExperiment MODE_INSTANTIATED
#define ALLOWED_EnterInitializationMode MODE_INSTANTIATED
#define ALLOWED_ExitInitializationMode MODE_INITIALIZATION
#define ALLOWED_Terminate (MODE_STEP_COMPLETE | MODE_STEP_FAILED | ME_MODES)
#define ALLOWED_Reset ALIVE
#define ALLOWED_Get READABLE
#define ALLOWED_SetReal (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE | ME_MODES)
#define ALLOWED_SetOther (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE | MODE_EVENT)
#define ALLOWED_FMUstate ALIVE
#define ALLOWED_GetDirectionalDerivative READABLE
#define ALLOWED_SetRealInputDerivatives (CS_ONLY | MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE)
#define ALLOWED_GetRealOutputDerivatives (CS_ONLY | MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_STEP_CANCELED | \
                                          MODE_TERMINATED | MODE_ERROR)
#define ALLOWED_DoStep (CS_ONLY | MODE_STEP_COMPLETE)
#define ALLOWED_CancelStep (CS_ONLY | MODE_STEP_IN_PROGRESS)
#define ALLOWED_Status (CS_ONLY | MODE_STEP_COMPLETE | MODE_STEP_IN_PROGRESS | MODE_STEP_FAILED | MODE_TERMINATED)

/* ---- logging ------------------------------------------------------------------ */

/* MinGW's gcc checks "printf" against Microsoft's rules; the C99 printf it links wants gnu_printf. */
#if defined(__MINGW32__)
#define PRINTF_LIKE(f, a) __attribute__((format(gnu_printf, f, a)))
#elif defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif

typedef enum { LOG_ERROR, LOG_WARNING, LOG_DISCARD, LOG_MODEL, LOG_CALLS, LOG_N_CATEGORIES } LogCategory;

/* Order as in ngfmu.codegen.LOG_CATEGORIES, i.e. as in modelDescription.xml. */
static const char *const LOG_CATEGORY_NAMES[LOG_N_CATEGORIES] = {
    "logStatusError", "logStatusWarning", "logStatusDiscard", "logModel", "logCalls"};

/* ---- instance and FMU state --------------------------------------------------- */

#define SNAPSHOT_MAGIC 0x4e47464d55535431ULL /* "NGFMUST1" */

/* Everything fmi2GetFMUstate captures: plain data only, so copies are memcpy. */
typedef struct {
    unsigned long long magic;
    char guid[40];
    size_t size;
    Mode mode;
    double time, start_time, stop_time, tolerance;
    int stop_time_defined, tolerance_defined;
    int initial_outputs_stale; /* parameters changed since the outputs were computed */
    int model_exchange;        /* instantiated as fmi2ModelExchange */
    int values_stale;          /* time or states changed since outputs and derivatives were computed */
    ModelValues values;
    ModelState model;
} Snapshot;

typedef struct {
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    int log_enabled[LOG_N_CATEGORIES];
    ModelEnv model_env;
    Snapshot s;
} Instance;

static void log_message(const Instance *inst, LogCategory category, fmi2Status status,
                        const char *format, ...) PRINTF_LIKE(4, 5);

static void log_message(const Instance *inst, LogCategory category, fmi2Status status,
                        const char *format, ...) {
    if (!inst || !inst->logger || !inst->log_enabled[category]) return;
    char text[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* The logger expands '#<type><vr>#' references, so a literal '#' is written '##'. */
    char escaped[2 * sizeof text];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '#') escaped[j++] = '#';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    inst->logger(inst->environment, inst->instance_name, status, LOG_CATEGORY_NAMES[category], "%s",
                 escaped);
}

/* Every fmi2Error leaves the instance in the error state, as the standard defines. */
static fmi2Status fail(Instance *inst, const char *function, const char *format, ...) PRINTF_LIKE(3, 4);

static fmi2Status fail(Instance *inst, const char *function, const char *format, ...) {
    char reason[768];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    log_message(inst, LOG_ERROR, fmi2Error, "%s: %s", function, reason);
    inst->s.mode = MODE_ERROR;
    return fmi2Error;
}

static const char *mode_name(Mode mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INITIALIZATION: return "Initialization Mode";
    case MODE_STEP_COMPLETE: return "Step Complete";
    case MODE_STEP_IN_PROGRESS: return "Step In Progress";
    case MODE_STEP_FAILED: return "Step Failed";
    case MODE_STEP_CANCELED: return "Step Canceled";
    case MODE_TERMINATED: return "Terminated";
    case MODE_ERROR: return "Error";
    case MODE_FATAL: return "Fatal";
    case MODE_EVENT: return "Event Mode";
    case MODE_CONTINUOUS_TIME: return "Continuous-Time Mode";
    }
    return "unknown";
}

/* Returns nonzero when the call is legal now; otherwise logs and enters the error state. */
static int allowed(Instance *inst, const char *function, int modes) {
    if (!inst) return 0;
    if ((modes & (CS_ONLY | ME_ONLY)) && inst->s.mode != MODE_FATAL &&
        !(modes & (inst->s.model_exchange ? ME_ONLY : CS_ONLY))) {
        fail(inst, function, "a %s function, but the instance is %s", (modes & CS_ONLY) ? "Co-Simulation" :
             "Model Exchange", inst->s.model_exchange ? "Model Exchange" : "Co-Simulation");
        return 0;
    }
    if (inst->s.mode & modes) {
        if (inst->log_enabled[LOG_CALLS]) log_message(inst, LOG_CALLS, fmi2OK, "%s", function);
        return 1;
    }
    if (inst->s.mode == MODE_FATAL) return 0;
    fail(inst, function, "illegal call sequence: not allowed in state %s", mode_name(inst->s.mode));
    return 0;
}

#define ENTER(function, modes)                                                     \
    Instance *inst = (Instance *)c;                                                \
    if (!allowed(inst, "fmi2" #function, (modes))) return fmi2Error

/* Model Exchange, in fmi2_model_exchange.h at the end of this file. */
static fmi2Status me_exit_initialization_mode(Instance *inst);
static fmi2Status me_directional_derivative(Instance *inst, const fmi2ValueReference vUnknown_ref[],
                                            size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                            const fmi2Real dvKnown[], fmi2Real dvUnknown[]);
static fmi2Status refresh_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr);
static fmi2Status refresh_initial_outputs(Instance *inst);

static void model_log(const ModelEnv *env, ModelLogLevel level, const char *message) {
    const Instance *inst = (const Instance *)env->instance;
    switch (level) {
    case MODEL_LOG_ERROR: log_message(inst, LOG_ERROR, fmi2Error, "%s", message); break;
    case MODEL_LOG_WARNING: log_message(inst, LOG_WARNING, fmi2Warning, "%s", message); break;
    case MODEL_LOG_INFO: log_message(inst, LOG_MODEL, fmi2OK, "%s", message); break;
    }
}

static fmi2Status from_model(Instance *inst, ModelStatus status) {
    if (status == MODEL_OK) return fmi2OK;
    if (status == MODEL_WARNING) return fmi2Warning;
    inst->s.mode = MODE_ERROR;
    return fmi2Error;
}

static void set_start_values(Snapshot *s) {
    memset(s, 0, sizeof *s);
    s->magic = SNAPSHOT_MAGIC;
    strncpy(s->guid, MODEL_GUID, sizeof s->guid - 1);
    s->size = sizeof *s;
    s->mode = MODE_INSTANTIATED;
    s->initial_outputs_stale = 1;
    for (int vr = 0; vr < MODEL_N_VARIABLES; vr++) {
        const VariableInfo *v = &model_variables[vr];
        if (!v->has_start) continue;
        switch (v->type) {
        case VT_REAL: s->values.real[v->slot] = v->start; break;
        case VT_INTEGER: s->values.integer[v->slot] = (int)v->start; break;
        case VT_BOOLEAN: s->values.boolean[v->slot] = v->start != 0.0; break;
        }
    }
}

/* ---- inquiry and lifecycle ---------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER(SetDebugLogging, ALLOWED_SetDebugLogging);
    if (nCategories == 0) {
        for (int k = 0; k < LOG_N_CATEGORIES; k++) inst->log_enabled[k] = loggingOn != fmi2False;
        return fmi2OK;
    }
    if (!categories) return fail(inst, "fmi2SetDebugLogging", "categories is NULL but nCategories = %zu", nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        for (int k = 0; k < LOG_N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], LOG_CATEGORY_NAMES[k]) == 0) found = k;
        if (found < 0)
            return fail(inst, "fmi2SetDebugLogging", "unknown log category \"%s\" (declared: logStatusError, "
                        "logStatusWarning, logStatusDiscard, logModel, logCalls)",
                        categories[i] ? categories[i] : "(null)");
    }
    for (size_t i = 0; i < nCategories; i++)
        for (int k = 0; k < LOG_N_CATEGORIES; k++)
            if (strcmp(categories[i], LOG_CATEGORY_NAMES[k]) == 0) inst->log_enabled[k] = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; /* the models need no resources */
    (void)visible;
    Instance probe; /* logs a refusal through the importer's logger before any allocation */
    memset(&probe, 0, sizeof probe);
    probe.instance_name = (char *)(instanceName ? instanceName : "");
    probe.logger = functions ? functions->logger : NULL;
    probe.environment = functions ? functions->componentEnvironment : NULL;
    probe.log_enabled[LOG_ERROR] = 1;
    if (!functions) return NULL;
    if (!instanceName || !instanceName[0]) {
        log_message(&probe, LOG_ERROR, fmi2Error, "fmi2Instantiate: instanceName is missing or empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(fmuType == fmi2ModelExchange && MODEL_N_STATES > 0)) {
        log_message(&probe, LOG_ERROR, fmi2Error, "fmi2Instantiate: %s supports %s (fmuType = %d)",
                    MODEL_IDENTIFIER_STRING,
                    MODEL_N_STATES > 0 ? "Co-Simulation and Model Exchange" : "Co-Simulation only", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&probe, LOG_ERROR, fmi2Error,
                    "fmi2Instantiate: GUID \"%s\" does not match this binary's GUID \"%s\"",
                    fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    char *name = inst ? malloc(strlen(instanceName) + 1) : NULL;
    if (!name) {
        free(inst);
        log_message(&probe, LOG_ERROR, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    strcpy(name, instanceName);
    inst->instance_name = name;
    inst->logger = functions->logger;
    inst->environment = functions->componentEnvironment;
    inst->log_enabled[LOG_ERROR] = inst->log_enabled[LOG_WARNING] = inst->log_enabled[LOG_DISCARD] = 1;
    inst->log_enabled[LOG_MODEL] = inst->log_enabled[LOG_CALLS] = loggingOn != fmi2False;
    inst->model_env.log = model_log;
    inst->model_env.instance = inst;
    set_start_values(&inst->s);
    inst->s.model_exchange = fmuType == fmi2ModelExchange;
    log_message(inst, LOG_CALLS, fmi2OK, "fmi2Instantiate: %s (GUID %s)", MODEL_IDENTIFIER_STRING, MODEL_GUID);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    if (!(inst->s.mode & (ALLOWED_FreeInstance | MODE_FATAL)))
        log_message(inst, LOG_ERROR, fmi2Error, "fmi2FreeInstance: illegal call sequence: not allowed in state %s",
                    mode_name(inst->s.mode));
    free(inst->instance_name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(SetupExperiment, ALLOWED_SetupExperiment);
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment", "startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(inst, "fmi2SetupExperiment", "stopTime = %.17g must be finite and >= startTime = %.17g",
                    stopTime, startTime);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return fail(inst, "fmi2SetupExperiment", "tolerance = %g must be finite and > 0", tolerance);
    inst->s.start_time = inst->s.time = startTime;
    inst->s.stop_time_defined = stopTimeDefined != fmi2False;
    inst->s.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->s.tolerance_defined = toleranceDefined != fmi2False;
    inst->s.tolerance = toleranceDefined ? tolerance : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER(EnterInitializationMode, ALLOWED_EnterInitializationMode);
    inst->s.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER(ExitInitializationMode, ALLOWED_ExitInitializationMode);
    if (inst->s.model_exchange) return me_exit_initialization_mode(inst);
    ModelStatus status = model_initialize(&inst->s.model, &inst->s.values, inst->s.start_time,
                                          inst->s.tolerance_defined, inst->s.tolerance, &inst->model_env);
    if (status == MODEL_ERROR) return from_model(inst, status);
    inst->s.initial_outputs_stale = 0;
    inst->s.values_stale = MODEL_N_STATES > 0; /* derivatives: computed when read */
    inst->s.mode = MODE_STEP_COMPLETE;
    return from_model(inst, status);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER(Terminate, ALLOWED_Terminate);
    inst->s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER(Reset, ALLOWED_Reset);
    const int model_exchange = inst->s.model_exchange;
    set_start_values(&inst->s);
    inst->s.model_exchange = model_exchange;
    return fmi2OK;
}

/* ---- getters and setters -------------------------------------------------------- */

static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean"};

static const VariableInfo *lookup(Instance *inst, const char *function, fmi2ValueReference vr,
                                  VariableType type) {
    if (vr >= MODEL_N_VARIABLES) {
        fail(inst, function, "unknown value reference %u (%s has %d variables)", (unsigned)vr,
             MODEL_IDENTIFIER_STRING, MODEL_N_VARIABLES);
        return NULL;
    }
    const VariableInfo *v = &model_variables[vr];
    if (v->type != type) {
        fail(inst, function, "value reference %u is %s, of type %s", (unsigned)vr, v->name, TYPE_NAMES[v->type]);
        return NULL;
    }
    return v;
}

static int arrays_present(Instance *inst, const char *function, size_t nvr, const void *vr, const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        fail(inst, function, "%s is NULL but nvr = %zu", vr ? "value[]" : "vr[]", nvr);
        return 0;
    }
    return 1;
}

/* In Initialization Mode the outputs follow the parameters set so far. */
static fmi2Status refresh_initial_outputs(Instance *inst) {
    if (inst->s.mode != MODE_INITIALIZATION || !inst->s.initial_outputs_stale) return fmi2OK;
    ModelStatus status = model_initial_outputs(&inst->s.values, &inst->model_env);
    if (status == MODEL_ERROR) return from_model(inst, status);
    inst->s.initial_outputs_stale = 0;
    return fmi2OK;
}

#define GET_VALUES(function, vtype, array, convert)                                   \
    if (!arrays_present(inst, function, nvr, vr, value)) return fmi2Error;           \
    if (nvr > 0 && refresh_values(inst, vr, nvr) == fmi2Error) return fmi2Error;    \
    for (size_t i = 0; i < nvr; i++) {                                               \
        const VariableInfo *v = lookup(inst, function, vr[i], vtype);                \
        if (!v) return fmi2Error;                                                    \
        value[i] = convert(inst->s.values.array[v->slot]);                           \
    }                                                                                \
    return fmi2OK

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? fmi2True : fmi2False)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER(GetReal, ALLOWED_Get);
    inst->s.values.real[R_time] = inst->s.time; /* the independent variable */
    if (nvr > 0 && vr && value) {
        ModelStatus status = model_prepare_reals(&inst->s.model, &inst->s.values, vr, nvr, &inst->model_env);
        if (status == MODEL_ERROR) return from_model(inst, status);
    }
    GET_VALUES("fmi2GetReal", VT_REAL, real, AS_IS);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ENTER(GetInteger, ALLOWED_Get);
    GET_VALUES("fmi2GetInteger", VT_INTEGER, integer, AS_IS);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ENTER(GetBoolean, ALLOWED_Get);
    GET_VALUES("fmi2GetBoolean", VT_BOOLEAN, boolean, AS_BOOLEAN);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER(GetString, ALLOWED_Get);
    if (!arrays_present(inst, "fmi2GetString", nvr, vr, value)) return fmi2Error;
    if (nvr > 0)
        return fail(inst, "fmi2GetString", "unknown value reference %u (%s has no String variables)",
                    (unsigned)vr[0], MODEL_IDENTIFIER_STRING);
    return fmi2OK;
}

/* Whether the standard lets this variable be set in the current mode. */
static int settable_now(const VariableInfo *v, Mode mode) {
    if (v->causality == CAUSALITY_INPUT) return 1;
    if (v->causality != CAUSALITY_PARAMETER || v->variability == VARIABILITY_CONSTANT) return 0;
    if (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION)) return 1;
    return v->variability == VARIABILITY_TUNABLE;
}

static const char *CAUSALITY_NAMES[] = {"parameter", "input", "output", "independent", "local"};

static int check_settable(Instance *inst, const char *function, const VariableInfo *v) {
    if (settable_now(v, inst->s.mode)) return 1;
    if (v->causality == CAUSALITY_PARAMETER)
        fail(inst, function, "%s is a fixed parameter and cannot be set in state %s", v->name,
             mode_name(inst->s.mode));
    else
        fail(inst, function, "%s has causality %s and cannot be set", v->name, CAUSALITY_NAMES[v->causality]);
    return 0;
}

/* The shortest %g text that reads back as x: "0.001", not "0.001000000000000000021". */
static void format_shortest(double x, char *text, size_t size) {
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(text, size, "%.*g", digits, x);
        if (strtod(text, NULL) == x) return;
    }
}

static void format_range(const VariableInfo *v, char *text, size_t size) {
    char lo[32] = "-inf", hi[32] = "+inf";
    if (v->has_min) format_shortest(v->min, lo, sizeof lo);
    if (v->has_max) format_shortest(v->max, hi, sizeof hi);
    if (v->positive) {
        snprintf(text, size, "(0, %s]", hi);
    } else if (v->type == VT_REAL) {
        snprintf(text, size, "[%s, %s]", lo, hi);
    } else {
        snprintf(text, size, "[%.0f, %.0f]", v->has_min ? v->min : -2147483648.0,
                 v->has_max ? v->max : 2147483647.0);
    }
}

static int in_range(const VariableInfo *v, double x) {
    if (v->type == VT_REAL && !isfinite(x)) return 0;
    if (v->positive && !(x > 0)) return 0;
    if (v->has_min && x < v->min) return 0;
    if (v->has_max && x > v->max) return 0;
    return 1;
}

static int check_value(Instance *inst, const char *function, const VariableInfo *v, double x) {
    if (in_range(v, x)) return 1;
    char range[96], text[32];
    format_range(v, range, sizeof range);
    format_shortest(x, text, sizeof text);
    if (v->type == VT_REAL)
        fail(inst, function, "%s = %s%s%s is %s; valid range %s%s%s", v->name, text, v->unit[0] ? " " : "",
             v->unit, isfinite(x) ? "out of range" : "not finite", range, v->unit[0] ? " " : "", v->unit);
    else
        fail(inst, function, "%s = %.0f is out of range; valid range %s", v->name, x, range);
    return 0;
}

/* All values are checked before any is stored, so a rejected call changes nothing. */
#define SET_VALUES(function, vtype, array, convert)                                  \
    if (!arrays_present(inst, function, nvr, vr, value)) return fmi2Error;          \
    for (size_t i = 0; i < nvr; i++) {                                              \
        const VariableInfo *v = lookup(inst, function, vr[i], vtype);               \
        if (!v || !check_settable(inst, function, v) ||                             \
            !check_value(inst, function, v, (double)convert(value[i])))             \
            return fmi2Error;                                                       \
    }                                                                               \
    for (size_t i = 0; i < nvr; i++)                                                \
        inst->s.values.array[model_variables[vr[i]].slot] = convert(value[i]);     \
    if (nvr > 0) inst->s.initial_outputs_stale = 1;                                 \
    if (nvr > 0 && (inst->s.mode & ME_MODES)) inst->s.values_stale = 1;             \
    if (nvr > 0 && inst->s.mode == MODE_STEP_COMPLETE)                              \
        return from_model(inst, model_update_outputs(&inst->s.model, &inst->s.values, &inst->model_env)); \
    return fmi2OK

#define AS_INT_BOOLEAN(x) ((x) != fmi2False)

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ENTER(SetReal, ALLOWED_SetReal);
    SET_VALUES("fmi2SetReal", VT_REAL, real, AS_IS);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    ENTER(SetInteger, ALLOWED_SetOther);
    SET_VALUES("fmi2SetInteger", VT_INTEGER, integer, AS_IS);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ENTER(SetBoolean, ALLOWED_SetOther);
    SET_VALUES("fmi2SetBoolean", VT_BOOLEAN, boolean, AS_INT_BOOLEAN);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER(SetString, ALLOWED_SetOther);
    if (!arrays_present(inst, "fmi2SetString", nvr, vr, value)) return fmi2Error;
    if (nvr > 0)
        return fail(inst, "fmi2SetString", "unknown value reference %u (%s has no String variables)",
                    (unsigned)vr[0], MODEL_IDENTIFIER_STRING);
    return fmi2OK;
}

/* ---- FMU state ---------------------------------------------------------------- */

static int valid_snapshot(const Snapshot *s) {
    const unsigned mode = (unsigned)s->mode;
    const int one_alive_mode = (mode & ALIVE) == mode && mode != 0 && (mode & (mode - 1)) == 0;
    const unsigned cs_modes = MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_STEP_CANCELED;
    const int interface_mode = (s->model_exchange == 0 && !(mode & ME_MODES)) ||
                               (s->model_exchange == 1 && MODEL_N_STATES > 0 && !(mode & cs_modes));
    return s->magic == SNAPSHOT_MAGIC && s->size == sizeof *s && memchr(s->guid, '\0', sizeof s->guid) &&
           strcmp(s->guid, MODEL_GUID) == 0 && one_alive_mode && interface_mode;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(GetFMUstate, ALLOWED_FMUstate);
    if (!FMUstate) return fail(inst, "fmi2GetFMUstate", "FMUstate is NULL");
    if (*FMUstate && !valid_snapshot((const Snapshot *)*FMUstate))
        return fail(inst, "fmi2GetFMUstate", "*FMUstate is neither NULL nor a state of %s", MODEL_IDENTIFIER_STRING);
    Snapshot *copy = *FMUstate ? (Snapshot *)*FMUstate : calloc(1, sizeof *copy);
    if (!copy) return fail(inst, "fmi2GetFMUstate", "out of memory");
    memcpy(copy, &inst->s, sizeof *copy);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER(SetFMUstate, ALLOWED_FMUstate);
    if (!FMUstate) return fail(inst, "fmi2SetFMUstate", "FMUstate is NULL");
    if (!valid_snapshot((const Snapshot *)FMUstate))
        return fail(inst, "fmi2SetFMUstate", "FMUstate is not a state of %s", MODEL_IDENTIFIER_STRING);
    if (((const Snapshot *)FMUstate)->model_exchange != inst->s.model_exchange)
        return fail(inst, "fmi2SetFMUstate", "FMUstate is a state of a %s instance, this one is %s",
                    inst->s.model_exchange ? "Co-Simulation" : "Model Exchange",
                    inst->s.model_exchange ? "Model Exchange" : "Co-Simulation");
    memcpy(&inst->s, FMUstate, sizeof inst->s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(FreeFMUstate, ALLOWED_FMUstate);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized form: the snapshot's bytes, then their 64-bit FNV-1a hash, so that damaged
 * or hand-made bytes are refused instead of becoming a state with arbitrary values. */
typedef unsigned long long Checksum;
#define SERIALIZED_SIZE (sizeof(Snapshot) + sizeof(Checksum))

static Checksum fnv1a(const void *data, size_t size) {
    const unsigned char *bytes = (const unsigned char *)data;
    Checksum hash = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < size; i++) hash = (hash ^ bytes[i]) * 0x100000001b3ULL;
    return hash;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER(SerializedFMUstateSize, ALLOWED_FMUstate);
    if (!size) return fail(inst, "fmi2SerializedFMUstateSize", "size is NULL");
    if (!FMUstate || !valid_snapshot((const Snapshot *)FMUstate))
        return fail(inst, "fmi2SerializedFMUstateSize", "FMUstate is not a state of %s", MODEL_IDENTIFIER_STRING);
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER(SerializeFMUstate, ALLOWED_FMUstate);
    if (!FMUstate || !valid_snapshot((const Snapshot *)FMUstate))
        return fail(inst, "fmi2SerializeFMUstate", "FMUstate is not a state of %s", MODEL_IDENTIFIER_STRING);
    if (!serializedState) return fail(inst, "fmi2SerializeFMUstate", "serializedState is NULL");
    if (size < SERIALIZED_SIZE)
        return fail(inst, "fmi2SerializeFMUstate", "size = %zu is smaller than the %zu bytes needed", size,
                    SERIALIZED_SIZE);
    const Checksum hash = fnv1a(FMUstate, sizeof(Snapshot));
    memcpy(serializedState, FMUstate, sizeof(Snapshot));
    memcpy(serializedState + sizeof(Snapshot), &hash, sizeof hash);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ENTER(DeSerializeFMUstate, ALLOWED_FMUstate);
    if (!serializedState || !FMUstate) return fail(inst, "fmi2DeSerializeFMUstate", "a pointer argument is NULL");
    Snapshot incoming;
    if (size != SERIALIZED_SIZE)
        return fail(inst, "fmi2DeSerializeFMUstate", "size = %zu, but a serialized state of %s has %zu bytes",
                    size, MODEL_IDENTIFIER_STRING, SERIALIZED_SIZE);
    Checksum hash;
    memcpy(&incoming, serializedState, sizeof incoming);
    memcpy(&hash, serializedState + sizeof incoming, sizeof hash);
    if (hash != fnv1a(&incoming, sizeof incoming))
        return fail(inst, "fmi2DeSerializeFMUstate", "the bytes are damaged (checksum mismatch)");
    if (!valid_snapshot(&incoming))
        return fail(inst, "fmi2DeSerializeFMUstate", "the bytes are not a serialized state of %s (GUID %s)",
                    MODEL_IDENTIFIER_STRING, MODEL_GUID);
    if (*FMUstate && !valid_snapshot((const Snapshot *)*FMUstate))
        return fail(inst, "fmi2DeSerializeFMUstate", "*FMUstate is neither NULL nor a state of %s",
                    MODEL_IDENTIFIER_STRING);
    Snapshot *copy = *FMUstate ? (Snapshot *)*FMUstate : calloc(1, sizeof *copy);
    if (!copy) return fail(inst, "fmi2DeSerializeFMUstate", "out of memory");
    memcpy(copy, &incoming, sizeof *copy);
    *FMUstate = copy;
    return fmi2OK;
}

/* ---- not provided (declared so in modelDescription.xml) ------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER(GetDirectionalDerivative, ALLOWED_GetDirectionalDerivative);
    if (inst->s.model_exchange)
        return me_directional_derivative(inst, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
    return fail(inst, "fmi2GetDirectionalDerivative", "not provided in Co-Simulation "
                "(providesDirectionalDerivative = false)");
}

/* FMI 2.0.4 section 4.2.3: the order-th derivatives (order >= 1) of Real inputs with respect
 * to the beginning of the coming communication step, under the restrictions of fmi2SetReal
 * (Instantiated, Initialization Mode, Step Complete). The model uses them for the next
 * fmi2DoStep only; inputs whose derivatives are not set hold over the step. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    static const char function[] = "fmi2SetRealInputDerivatives";
    ENTER(SetRealInputDerivatives, ALLOWED_SetRealInputDerivatives);
    if (nvr == 0) return fmi2OK;
#if MODEL_MAX_INPUT_DERIVATIVE_ORDER > 0
    if (!arrays_present(inst, function, nvr, vr, value)) return fmi2Error;
    if (!order) return fail(inst, function, "order[] is NULL but nvr = %zu", nvr);
    for (size_t i = 0; i < nvr; i++) { /* every entry is checked before any is used */
        const VariableInfo *v = lookup(inst, function, vr[i], VT_REAL);
        if (!v) return fmi2Error;
        if (v->causality != CAUSALITY_INPUT)
            return fail(inst, function, "%s (value reference %u) is not an input", v->name, (unsigned)vr[i]);
        if (order[i] < 1 || order[i] > MODEL_MAX_INPUT_DERIVATIVE_ORDER)
            return fail(inst, function, "order = %d for %s is out of range; valid range [1, %d]", (int)order[i],
                        v->name, MODEL_MAX_INPUT_DERIVATIVE_ORDER);
        if (!isfinite(value[i]))
            return fail(inst, function, "derivative of order %d of %s = %g is not finite", (int)order[i], v->name,
                        value[i]);
    }
    ModelStatus status = MODEL_OK;
    for (size_t i = 0; i < nvr && status != MODEL_ERROR; i++)
        status = model_set_input_derivative(&inst->s.model, (int)vr[i], (int)order[i], value[i], &inst->model_env);
    return from_model(inst, status);
#else
    (void)vr, (void)order, (void)value;
    return fail(inst, function, "not supported (canInterpolateInputs = false)");
#endif
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER(GetRealOutputDerivatives, ALLOWED_GetRealOutputDerivatives);
    if (nvr == 0) return fmi2OK;
#if MODEL_MAX_OUTPUT_DERIVATIVE_ORDER > 0
    const char *function = "fmi2GetRealOutputDerivatives";
    if (!arrays_present(inst, function, nvr, vr, value)) return fmi2Error;
    if (!order) return fail(inst, function, "order[] is NULL but nvr = %zu", nvr);
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = lookup(inst, function, vr[i], VT_REAL);
        if (!v) return fmi2Error;
        if (v->causality != CAUSALITY_OUTPUT)
            return fail(inst, function, "%s is not an output (value reference %u)", v->name, (unsigned)vr[i]);
        if (order[i] < 1 || order[i] > MODEL_MAX_OUTPUT_DERIVATIVE_ORDER)
            return fail(inst, function, "order = %d for %s; valid range [1, %d] (maxOutputDerivativeOrder)",
                        (int)order[i], v->name, MODEL_MAX_OUTPUT_DERIVATIVE_ORDER);
        if (model_output_derivative(&inst->s.model, &inst->s.values, vr[i], order[i], &value[i]) != 0)
            return fail(inst, function, "%s has no derivative of order %d (an output without time derivatives)",
                        v->name, (int)order[i]);
    }
    return fmi2OK;
#else
    (void)vr, (void)order, (void)value;
    return fail(inst, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder = 0)");
#endif
}

/* ---- stepping ----------------------------------------------------------------- */

/* Masters compute t + h in floating point; accept their rounding, nothing more. */
static double time_slack(double t) { return 64 * 2.220446049250313e-16 * (fabs(t) > 1 ? fabs(t) : 1); }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER(DoStep, ALLOWED_DoStep);
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (!(isfinite(h) && h > 0))
        return fail(inst, "fmi2DoStep", "communicationStepSize = %g must be finite and > 0", h);
    if (!isfinite(t) || fabs(t - inst->s.time) > time_slack(inst->s.time))
        return fail(inst, "fmi2DoStep", "currentCommunicationPoint = %.17g is not the current time %.17g "
                    "(the previous communication point plus its step)", t, inst->s.time);
    const double t_end = inst->s.time + h;
    if (!isfinite(t_end))
        return fail(inst, "fmi2DoStep", "the step ends at a non-finite time");
    if (inst->s.stop_time_defined && t_end > inst->s.stop_time + time_slack(inst->s.stop_time))
        return fail(inst, "fmi2DoStep", "the step from %.17g by %.17g ends past stopTime = %.17g", t, h,
                    inst->s.stop_time);
    ModelStatus status = model_do_step(&inst->s.model, &inst->s.values, t_end, &inst->model_env);
    if (status == MODEL_ERROR) return from_model(inst, status);
    inst->s.time = t_end;
    inst->s.values_stale = MODEL_N_STATES > 0;
    return from_model(inst, status);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER(CancelStep, ALLOWED_CancelStep);
    return fmi2OK; /* unreachable: steps complete synchronously, never fmi2Pending */
}

static fmi2Status no_status(Instance *inst, const char *function, int kind) {
    log_message(inst, LOG_DISCARD, fmi2Discard, "%s: status kind %d is not available (%s runs synchronously)",
                function, kind, MODEL_IDENTIFIER_STRING);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER(GetStatus, ALLOWED_Status);
    (void)value;
    return no_status(inst, "fmi2GetStatus", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER(GetRealStatus, ALLOWED_Status);
    if (s != fmi2LastSuccessfulTime) return no_status(inst, "fmi2GetRealStatus", (int)s);
    if (!value) return fail(inst, "fmi2GetRealStatus", "value is NULL");
    *value = inst->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER(GetIntegerStatus, ALLOWED_Status);
    (void)value;
    return no_status(inst, "fmi2GetIntegerStatus", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER(GetBooleanStatus, ALLOWED_Status);
    if (s != fmi2Terminated) return no_status(inst, "fmi2GetBooleanStatus", (int)s);
    if (!value) return fail(inst, "fmi2GetBooleanStatus", "value is NULL");
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER(GetStringStatus, ALLOWED_Status);
    (void)value;
    return no_status(inst, "fmi2GetStringStatus", (int)s);
}

/* ---- Model Exchange ----------------------------------------------------------- */

#include "fmi2_model_exchange.h"
