/*
 * The Model Exchange part of the generic FMI 2.0 layer (FMI 2.0.4, chapter 3). It is
 * included at the end of fmi2_cosim.c and shares its instance, logging and state
 * machine: one binary serves both interface types, and an instance is of the type it
 * was instantiated as. A model with MODEL_N_STATES > 0 supplies the Model Exchange
 * functions of fmu_model.h; for the others these entry points exist (the standard's
 * binaries export them) but no instance can reach them.
 */
#ifndef FMI2_MODEL_EXCHANGE_H
#define FMI2_MODEL_EXCHANGE_H

#define ME_READABLE (MODE_INITIALIZATION | ME_MODES | MODE_TERMINATED | MODE_ERROR)
#define ALLOWED_EnterEventMode (ME_ONLY | ME_MODES)
#define ALLOWED_NewDiscreteStates (ME_ONLY | MODE_EVENT)
#define ALLOWED_EnterContinuousTimeMode (ME_ONLY | MODE_EVENT)
#define ALLOWED_CompletedIntegratorStep (ME_ONLY | MODE_CONTINUOUS_TIME)
#define ALLOWED_SetTime (ME_ONLY | ME_MODES)
#define ALLOWED_SetContinuousStates (ME_ONLY | MODE_CONTINUOUS_TIME)
#define ALLOWED_GetStateValues (ME_ONLY | ME_READABLE)
#define ALLOWED_GetNominals (ME_ONLY | MODE_INSTANTIATED | ME_MODES | MODE_TERMINATED | MODE_ERROR)

static const fmi2ValueReference STATE_VRS[ARRAY_SIZE_OR_ONE(MODEL_N_STATES)] = MODEL_STATE_VRS;
static const fmi2ValueReference DERIVATIVE_VRS[ARRAY_SIZE_OR_ONE(MODEL_N_STATES)] = MODEL_DERIVATIVE_VRS;

static int requests_local(const fmi2ValueReference vr[], size_t nvr) {
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] < MODEL_N_VARIABLES && model_variables[vr[i]].causality == CAUSALITY_LOCAL) return 1;
    return 0;
}

/* Outputs and derivatives follow the time, states and parameters before any read. In
 * Co-Simulation only the derivatives are computed here, and only when asked for. */
static fmi2Status refresh_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr) {
#if MODEL_N_STATES > 0
    if (inst->s.mode == MODE_INITIALIZATION) {
        const int stale = inst->s.initial_outputs_stale;
        if (refresh_initial_outputs(inst) == fmi2Error) return fmi2Error;
        if (stale) model_derivatives(&inst->s.values, inst->s.time, inst->s.start_time);
        return fmi2OK;
    }
    if (inst->s.values_stale && (inst->s.model_exchange || requests_local(vr, nvr))) {
        model_derivatives(&inst->s.values, inst->s.time, inst->s.start_time);
        if (inst->s.model_exchange) model_me_outputs(&inst->s.model, &inst->s.values);
        inst->s.values_stale = 0;
    }
    return fmi2OK;
#else
    (void)requests_local(vr, nvr);
    return refresh_initial_outputs(inst);
#endif
}

static fmi2Status me_exit_initialization_mode(Instance *inst) {
#if MODEL_N_STATES > 0
    ModelStatus status = model_me_initialize(&inst->s.model, &inst->s.values, &inst->model_env);
    if (status == MODEL_ERROR) return from_model(inst, status);
    inst->s.initial_outputs_stale = 0;
    inst->s.values_stale = 1;
    inst->s.mode = MODE_EVENT;
    return from_model(inst, status);
#else
    return fail(inst, "fmi2ExitInitializationMode", "%s has no Model Exchange", MODEL_IDENTIFIER_STRING);
#endif
}

static void state_names(char *text, size_t size) {
    size_t used = 0;
    text[0] = '\0';
    for (int i = 0; i < MODEL_N_STATES && used < size; i++)
        used += (size_t)snprintf(text + used, size - used, "%s%s (%u)", i ? ", " : "",
                                 model_variables[STATE_VRS[i]].name, (unsigned)STATE_VRS[i]);
}

static fmi2Status me_directional_derivative(Instance *inst, const fmi2ValueReference vUnknown_ref[],
                                            size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                            const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    static const char function[] = "fmi2GetDirectionalDerivative";
    if (!arrays_present(inst, function, nUnknown, vUnknown_ref, dvUnknown) ||
        !arrays_present(inst, function, nKnown, vKnown_ref, dvKnown))
        return fmi2Error;
    double seed[ARRAY_SIZE_OR_ONE(MODEL_N_STATES)] = {0};
    for (size_t j = 0; j < nKnown; j++) {
        int found = -1;
        for (int i = 0; i < MODEL_N_STATES; i++)
            if (vKnown_ref[j] == STATE_VRS[i]) found = i;
        if (found < 0) {
            char names[256];
            state_names(names, sizeof names);
            return fail(inst, function, "vKnown_ref[%zu] = %u is not a continuous state; the knowns are the "
                        "states %s", j, (unsigned)vKnown_ref[j], names);
        }
        seed[found] += dvKnown[j];
    }
    if (refresh_values(inst, NULL, 0) == fmi2Error) return fmi2Error;
    for (size_t i = 0; i < nUnknown; i++) {
        const VariableInfo *v = lookup(inst, function, vUnknown_ref[i], VT_REAL);
        if (!v) return fmi2Error;
#if MODEL_N_STATES > 0
        if (model_directional_derivative(&inst->s.values, inst->s.time, inst->s.start_time, (int)vUnknown_ref[i],
                                         seed, &dvUnknown[i]) == 0)
            continue;
#endif
        return fail(inst, function, "%s (value reference %u) depends on no state; the unknowns are the "
                    "derivatives and the outputs", v->name, (unsigned)vUnknown_ref[i]);
    }
    return fmi2OK;
}

static int count_is(Instance *inst, const char *function, const char *what, size_t n, size_t expected,
                    const void *array) {
    if (n != expected) {
        fail(inst, function, "%s = %zu, but %s has %zu", what, n, MODEL_IDENTIFIER_STRING, expected);
        return 0;
    }
    if (n > 0 && !array) {
        fail(inst, function, "the array is NULL but %s = %zu", what, n);
        return 0;
    }
    return 1;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER(EnterEventMode, ALLOWED_EnterEventMode);
    inst->s.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    ENTER(NewDiscreteStates, ALLOWED_NewDiscreteStates);
    if (!fmi2eventInfo) return fail(inst, "fmi2NewDiscreteStates", "fmi2eventInfo is NULL");
    /* no discrete states, no time or state events */
    fmi2eventInfo->newDiscreteStatesNeeded = fmi2False;
    fmi2eventInfo->terminateSimulation = fmi2False;
    fmi2eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->nextEventTimeDefined = fmi2False;
    fmi2eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER(EnterContinuousTimeMode, ALLOWED_EnterContinuousTimeMode);
    inst->s.mode = MODE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER(CompletedIntegratorStep, ALLOWED_CompletedIntegratorStep);
    if (!enterEventMode || !terminateSimulation)
        return fail(inst, "fmi2CompletedIntegratorStep", "%s is NULL",
                    enterEventMode ? "terminateSimulation" : "enterEventMode");
    if (refresh_values(inst, NULL, 0) == fmi2Error) return fmi2Error;
#if MODEL_N_STATES > 0
    model_me_completed_step(&inst->s.model, &inst->s.values);
#endif
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ENTER(SetTime, ALLOWED_SetTime);
    if (!isfinite(time)) return fail(inst, "fmi2SetTime", "time = %g is not finite", time);
    inst->s.time = time;
    inst->s.values_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ENTER(SetContinuousStates, ALLOWED_SetContinuousStates);
    if (!count_is(inst, "fmi2SetContinuousStates", "nx", nx, MODEL_N_STATES, x)) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return fail(inst, "fmi2SetContinuousStates", "x[%zu] (%s) = %g is not finite", i,
                        model_variables[STATE_VRS[i]].name, x[i]);
    for (size_t i = 0; i < nx; i++) inst->s.values.real[model_variables[STATE_VRS[i]].slot] = x[i];
    inst->s.values_stale = 1;
    return fmi2OK;
}

static fmi2Status copy_reals(Instance *inst, const char *function, const fmi2ValueReference vrs[],
                             fmi2Real out[], size_t n) {
    if (!count_is(inst, function, "nx", n, MODEL_N_STATES, out)) return fmi2Error;
    if (refresh_values(inst, NULL, 0) == fmi2Error) return fmi2Error;
    for (size_t i = 0; i < n; i++) out[i] = inst->s.values.real[model_variables[vrs[i]].slot];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ENTER(GetDerivatives, ALLOWED_GetStateValues);
    return copy_reals(inst, "fmi2GetDerivatives", DERIVATIVE_VRS, derivatives, nx);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ENTER(GetContinuousStates, ALLOWED_GetStateValues);
    return copy_reals(inst, "fmi2GetContinuousStates", STATE_VRS, x, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ENTER(GetEventIndicators, ALLOWED_GetStateValues);
    if (ni != 0) return count_is(inst, "fmi2GetEventIndicators", "ni", ni, 0, eventIndicators), fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ENTER(GetNominalsOfContinuousStates, ALLOWED_GetNominals);
    if (!count_is(inst, "fmi2GetNominalsOfContinuousStates", "nx", nx, MODEL_N_STATES, x_nominal)) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0; /* the states are components of a unit vector */
    return fmi2OK;
}

#endif
