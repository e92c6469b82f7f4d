/*
 * dop853.h -- adaptive Dormand-Prince 8(5,3) integrator with 7th-order dense
 * output (Hairer, Norsett & Wanner, "Solving Ordinary Differential Equations I",
 * Sec. II.10; the algorithm of Hairer's DOP853 and of scipy.integrate.DOP853).
 *
 * Design constraints (the integrator is embedded in FMI 2.0 FMUs):
 *   - plain C99, no malloc, no global mutable state, no locale / FP-environment
 *     changes;
 *   - the state struct Dop853 contains no pointers: it may be copied with
 *     memcpy (fmi2GetFMUstate / fmi2SetFMUstate) or serialized byte-wise and
 *     restored on the same platform; continuing from a copy gives bit-identical
 *     results.  The right-hand side and its context are passed to every call
 *     instead of being stored.
 *   - forward integration only (h > 0).
 *
 * Typical use:
 *     Dop853 s;
 *     if (dop853_init(&s, n, t0, y0, rtol, atol, hmax, rhs, ctx) != DOP853_OK) ...
 *     while (s.t < t_end) {
 *         if (dop853_step(&s, rhs, ctx) != DOP853_OK) ...
 *         dop853_prepare_dense(&s, rhs, ctx);   (only if dense output is needed)
 *         ... dop853_dense(&s, t_out, y_out) for t_out in [s.t_old, s.t] ...
 *     }
 * dop853_step has no end time: it always takes one full adaptive step, so the
 * last step usually overshoots t_end; use dop853_dense to obtain the solution
 * at communication points inside [s.t_old, s.t].
 * The step and the dense stages are inline templates in dop853_step.h, for a caller that
 * evaluates its right-hand side better at all the nodes of a step at once, or inlined
 * (the drift propagator's moving base, which inlines drift_rhs).
 */
#ifndef NGFMU_DOP853_H
#define NGFMU_DOP853_H

#ifdef __cplusplus
extern "C" {
#endif

#define DOP853_MAX_DIM 6
/* stages of a step with its dense output: the nodes c_0 ... c_15 of dop853_tableau.h */
#define DOP853_N_NODES 16

/* Right-hand side y' = f(t, y).  Must write dydt[0..n-1]; must not keep
 * pointers to y or dydt.  Non-finite outputs are detected by the integrator. */
typedef void (*Dop853Rhs)(double t, const double *y, double *dydt, const void *ctx);

typedef struct {
    int n;                         /* dimension, 1..DOP853_MAX_DIM */
    double rtol, atol;             /* error tolerances (scalar) */
    double hmax;                   /* maximum step size (> 0) */
    double t_stop;                 /* no step crosses it; a step that reaches it ends on it
                                      exactly (+inf after init: no bound) */
    double t;                      /* time at the end of the last accepted step */
    double y[DOP853_MAX_DIM];      /* solution at t */
    double f[DOP853_MAX_DIM];      /* derivative at t (FSAL) */
    double h;                      /* proposed next step size */
    double t_old;                  /* start of the last accepted step */
    double dense[8][DOP853_MAX_DIM];  /* dense-output coefficients of [t_old, t]; rows 0..3
                                         are set by dop853_step, rows 4..7 by
                                         dop853_prepare_dense */
    double k_stage[16][DOP853_MAX_DIM]; /* stage derivatives of the last accepted step
                                         (0..12 by dop853_step, 13..15 by
                                         dop853_prepare_dense) */
    double h_step;                 /* size of the last accepted step (t - t_old) */
    double facold;                 /* step-size controller memory */
    int has_dense;                 /* a step has been accepted since init */
    int dense_ready;               /* dense rows 4..7 valid for the current step */
    int last_rejected;
    long n_steps, n_rejected, n_rhs;
} Dop853;

typedef enum {
    DOP853_OK = 0,
    DOP853_BAD_ARGUMENT = -1,
    DOP853_STEP_TOO_SMALL = -2,
    DOP853_NOT_FINITE = -3,
    DOP853_TOO_MANY_REJECTIONS = -4,
    DOP853_TOO_MANY_STEPS = -5 /* a caller's work bound was reached */
} Dop853Status;

/* Initialise *s at (t0, y0): validates the arguments, evaluates f(t0, y0) and
 * chooses the initial step size as Hairer's HINIT (2 rhs calls).
 * Requirements: 1 <= n <= DOP853_MAX_DIM, t0 and y0 finite, rtol > 0 finite,
 * atol >= 0 finite, hmax > 0 (may be +inf), rhs != NULL; otherwise
 * DOP853_BAD_ARGUMENT is returned and *s is zeroed (so that later calls on it
 * fail with DOP853_BAD_ARGUMENT too).  DOP853_NOT_FINITE if f(t0, y0) is not
 * finite.  y0 may alias s->y. */
Dop853Status dop853_init(Dop853 *s, int n, double t0, const double *y0, double rtol,
                         double atol, double hmax, Dop853Rhs rhs, const void *ctx);

/* one accepted step forward (rejected trials are retried internally); updates t,y,f
 *
 * The dense output is lazy: the step stores the stage derivatives and the cheap
 * dense rows 0..3 and marks the 7th-order coefficients not ready
 * (s->dense_ready = 0); dop853_prepare_dense computes them (3 rhs calls) only
 * when dense output is requested.  An accepted step costs 12 rhs calls (11
 * stages + FSAL), each rejected trial at most 11.
 *
 * Step-size control as in Hairer's DOP853: safety 0.9, 0.333 <= h_new/h <= 6,
 * beta = 0 (no Lund stabilisation), h_new <= hmax, no growth right after a
 * rejection.  A trial whose stages or result are not finite is rejected and the
 * step size is divided by 3.  s->last_rejected is set to 1 if this call
 * rejected at least one trial, else 0; n_steps, n_rejected and n_rhs count
 * accepted steps, rejected trials and rhs calls since init.  s->h may be
 * changed between calls (e.g. after restoring a state), s->hmax too.  On
 * failure the accepted state (t, y, f, dense) is left unchanged, s->h holds the
 * last trial step size, and the status is
 *   DOP853_BAD_ARGUMENT        invalid or corrupted state, rhs == NULL;
 *   DOP853_NOT_FINITE          f at the current point is not finite, or the
 *                              step became too small / too many trials were
 *                              rejected because the rhs kept returning NaN/Inf;
 *   DOP853_STEP_TOO_SMALL      0.1*h <= |t|*DBL_EPSILON;
 *   DOP853_TOO_MANY_REJECTIONS 100 consecutive rejected trials. */
Dop853Status dop853_step(Dop853 *s, Dop853Rhs rhs, const void *ctx);

/* Sets the time no step may cross (t_stop >= s->t; +inf removes the bound). A step that
 * would pass it is shortened to end exactly on t_stop, so a caller can change the
 * right-hand side there (dop853_refresh_derivative after the change) and no step, nor its
 * dense output, spans the change. A step so shortened keeps the step-size proposal it
 * started with. At s->t == t_stop dop853_step fails with DOP853_STEP_TOO_SMALL. */
void dop853_set_stop(Dop853 *s, double t_stop);

/* Compute the 7th-order dense-output coefficients of the last accepted step
 * (the three extra stages, 3 rhs calls) if they are not ready yet; a no-op if
 * they are, before any step, or on an invalid state.  rhs and ctx must be those
 * of the step.  The result is bit-identical to an eager computation.  Because
 * the extra stages are evaluated after the step was accepted, a non-finite
 * extra stage can no longer cause the step to be retried: the coefficients
 * (and so interior dense outputs) are then non-finite, while s->y, s->f and
 * the end-point outputs stay valid.  May be called after
 * dop853_refresh_derivative: it uses the stored (unprojected) stages. */
void dop853_prepare_dense(Dop853 *s, Dop853Rhs rhs, const void *ctx);

/* dense output at t in [t_old, t] (clamp if slightly outside); before any step returns y
 *
 * Requires dop853_prepare_dense after the last step for t strictly inside
 * (t_old, t).  If the coefficients are not prepared, the end points are still
 * exact (s->y for t >= s->t, the step's start value for t <= s->t_old) and
 * interior points give NaN (never stale or uninitialised coefficients).
 *
 * t outside [t_old, t] is clamped to the interval (no extrapolation); at the
 * right end point s->y itself is returned, at the left end point the start
 * value of the step.  A NaN t gives NaN outputs.  Writes y_out[0..n-1]. */
void dop853_dense(const Dop853 *s, double t, double *y_out);

/* projection hook: after a step the caller may modify s->y; this recomputes s->f consistently (one rhs call)
 *
 * The dense-output coefficients of the current interval are not changed: they
 * still describe the unprojected step (only dop853_dense at exactly s->t
 * returns the modified s->y).  The next step starts from the modified s->y. */
void dop853_refresh_derivative(Dop853 *s, Dop853Rhs rhs, const void *ctx);

/* Static English description of a status code (never NULL). */
const char *dop853_status_message(Dop853Status st);

#ifdef __cplusplus
}
#endif

#endif /* NGFMU_DOP853_H */
