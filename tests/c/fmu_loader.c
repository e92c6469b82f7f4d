/*
 * Portable FMI 2.0 Co-Simulation loader: loads an FMU binary at run time
 * (LoadLibrary/GetProcAddress on Windows, dlopen/dlsym elsewhere), resolves all 34
 * functions a Co-Simulation FMU must export, and runs 30 days with hourly steps.
 * Used by tests/test_platforms.py to run the win64 DLL under wine and the linux64
 * .so natively, from the same source.
 *
 * Usage: fmu_loader BINARY GUID NAME:VR[,NAME:VR...] [VR=VALUE ...]
 *   BINARY      the shared library (binaries/<platform>/<id>.<so|dll|dylib>)
 *   GUID        the guid of modelDescription.xml, passed to fmi2Instantiate
 *   NAME:VR     the Real outputs to print, e.g. k_x:11,k_y:12,k_z:13
 *   VR=VALUE    Real parameters set before fmi2EnterInitializationMode
 * Prints a header "time,NAME,..." and then one line per communication point,
 * t = 0 included, every number with %.17g. Exit status: 0 ok, 1 usage, 2 the binary
 * does not load or lacks functions, 3 an FMI call did not return fmi2OK.
 */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L
#endif

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
typedef HMODULE Library;
#else
#include <dlfcn.h>
typedef void *Library;
#endif

#include "fmi2FunctionTypes.h"

#define HOUR 3600.0
#define N_STEPS (30 * 24)
#define MAX_OUTPUTS 32
#define MAX_PARAMETERS 64

/* The 25 common and the 9 Co-Simulation functions of FMI 2.0. */
#define FMI2_CS_FUNCTIONS(X)                                                                  \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)       \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate)      \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)     \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)                  \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                     \
    X(GetDirectionalDerivative)                                                               \
    X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep) X(CancelStep)            \
    X(GetStatus) X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)

#define DECLARE_MEMBER(name) fmi2##name##TYPE *name;
typedef struct {
    FMI2_CS_FUNCTIONS(DECLARE_MEMBER)
} Fmi2;

typedef void (*GenericFunction)(void);

static void die(int status, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((noreturn, format(printf, 2, 3)))
#endif
    ;

static void die(int status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    fputs("fmu_loader: ", stderr);
    vfprintf(stderr, format, args);
    fputc('\n', stderr);
    va_end(args);
    exit(status);
}

static Library open_library(const char *path) {
#if defined(_WIN32)
    Library lib = LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!lib) die(2, "LoadLibraryEx(\"%s\") failed: Windows error %lu", path,
                  (unsigned long)GetLastError());
#else
    Library lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) die(2, "dlopen(\"%s\") failed: %s", path, dlerror());
#endif
    return lib;
}

static void close_library(Library lib) {
#if defined(_WIN32)
    FreeLibrary(lib);
#else
    dlclose(lib);
#endif
}

/* The address of an exported function, or NULL. The object-to-function pointer
 * conversion goes through memcpy, which ISO C permits (a cast would not). */
static GenericFunction resolve(Library lib, const char *name) {
    GenericFunction function = NULL;
#if defined(_WIN32)
    FARPROC address = GetProcAddress(lib, name);
#else
    void *address = dlsym(lib, name);
#endif
    if (address) memcpy(&function, &address, sizeof function);
    return function;
}

static void logger(fmi2ComponentEnvironment environment, fmi2String instance_name,
                   fmi2Status status, fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)environment;
    va_start(args, message);
    fprintf(stderr, "[%d] %s %s: ", (int)status, instance_name ? instance_name : "?",
            category ? category : "?");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static void check(fmi2Status status, const char *call) {
    if (status != fmi2OK) die(3, "%s returned status %d", call, (int)status);
}

static unsigned long parse_vr(const char *text, const char *what) {
    char *end;
    unsigned long vr = strtoul(text, &end, 10);
    if (end == text || (*end && *end != ',' && *end != '='))
        die(1, "bad value reference in %s \"%s\"", what, text);
    return vr;
}

int main(int argc, char **argv) {
    fmi2ValueReference out_vr[MAX_OUTPUTS], par_vr[MAX_PARAMETERS];
    fmi2Real out[MAX_OUTPUTS], par[MAX_PARAMETERS];
    char out_names[MAX_OUTPUTS][64];
    size_t n_out = 0, n_par = 0;
    if (argc < 4)
        die(1, "usage: fmu_loader BINARY GUID NAME:VR[,NAME:VR...] [VR=VALUE ...]");

    for (const char *p = argv[3]; *p;) {
        const char *colon = strchr(p, ':');
        if (!colon || colon == p || (size_t)(colon - p) >= sizeof out_names[0] ||
            n_out == MAX_OUTPUTS)
            die(1, "bad output list \"%s\"", argv[3]);
        memcpy(out_names[n_out], p, (size_t)(colon - p));
        out_names[n_out][colon - p] = '\0';
        out_vr[n_out++] = (fmi2ValueReference)parse_vr(colon + 1, "output list");
        p = strchr(colon, ',');
        p = p ? p + 1 : colon + strlen(colon);
    }
    for (int i = 4; i < argc; i++) {
        const char *equals = strchr(argv[i], '=');
        char *end;
        if (!equals || n_par == MAX_PARAMETERS) die(1, "bad parameter \"%s\"", argv[i]);
        par_vr[n_par] = (fmi2ValueReference)parse_vr(argv[i], "parameter");
        par[n_par] = strtod(equals + 1, &end);
        if (end == equals + 1 || *end) die(1, "bad parameter value \"%s\"", argv[i]);
        n_par++;
    }

    Library lib = open_library(argv[1]);
    Fmi2 fmi;
    int n_missing = 0;
#define RESOLVE(name)                                                                         \
    fmi.name = (fmi2##name##TYPE *)resolve(lib, "fmi2" #name);                                \
    if (!fmi.name) {                                                                          \
        fprintf(stderr, "fmu_loader: %s does not export fmi2" #name "\n", argv[1]);           \
        n_missing++;                                                                          \
    }
    FMI2_CS_FUNCTIONS(RESOLVE)
#undef RESOLVE
    if (n_missing) die(2, "%d of the 34 FMI 2.0 Co-Simulation functions are missing", n_missing);

    if (strcmp(fmi.GetVersion(), "2.0") != 0)
        die(3, "fmi2GetVersion() = \"%s\", expected \"2.0\"", fmi.GetVersion());
    if (strcmp(fmi.GetTypesPlatform(), fmi2TypesPlatform) != 0)
        die(3, "fmi2GetTypesPlatform() = \"%s\", expected \"%s\"", fmi.GetTypesPlatform(),
            fmi2TypesPlatform);

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi.Instantiate("fmu_loader", fmi2CoSimulation, argv[2], NULL, &callbacks,
                                      fmi2False, fmi2False);
    if (!c) die(3, "fmi2Instantiate failed (wrong GUID \"%s\"?)", argv[2]);
    if (n_par) check(fmi.SetReal(c, par_vr, n_par, par), "fmi2SetReal (parameters)");
    check(fmi.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, N_STEPS * HOUR),
          "fmi2SetupExperiment");
    check(fmi.EnterInitializationMode(c), "fmi2EnterInitializationMode");
    check(fmi.ExitInitializationMode(c), "fmi2ExitInitializationMode");

    printf("time");
    for (size_t j = 0; j < n_out; j++) printf(",%s", out_names[j]);
    printf("\n");
    for (int step = 0; step <= N_STEPS; step++) {
        double t = step * HOUR;
        if (step > 0) check(fmi.DoStep(c, (step - 1) * HOUR, HOUR, fmi2True), "fmi2DoStep");
        check(fmi.GetReal(c, out_vr, n_out, out), "fmi2GetReal");
        printf("%.17g", t);
        for (size_t j = 0; j < n_out; j++) printf(",%.17g", out[j]);
        printf("\n");
    }
    check(fmi.Terminate(c), "fmi2Terminate");
    fmi.FreeInstance(c);
    close_library(lib);
    return fflush(stdout) == 0 ? 0 : 3;
}
