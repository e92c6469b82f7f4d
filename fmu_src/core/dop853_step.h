/*
 * dop853_step.h -- the DOP853 step and dense-output stages as inline templates.
 *
 * dop853.c instantiates them for dop853_step and dop853_prepare_dense with a right-hand side
 * called through a pointer. A caller whose right-hand side is cheaper evaluated at all the
 * nodes of a step at once, or inlined, instantiates them with its own functions, which the
 * compiler then inlines (the drift propagator's moving base: drift_rhs, no prepare):
 *   prepare(t0, h, work)              before the stages of a trial step [t0, t0 + h] and
 *                                     before the extra dense stages of the accepted step;
 *   eval(node, t, y, dydt, work)      f(t, y) at stage `node` of that step (1 .. 15):
 *                                     t = t0 + dop853_C[node] * h, except node 12 (the
 *                                     FSAL derivative), at the step's end t0 + h as rounded
 *                                     (or the stop it was shortened to).
 * Both must compute f(t, y) of one and the same field for the results to mean anything; the
 * checks of dop853_step (a valid state, a non-NULL function) are the caller's.
 */
#ifndef NGFMU_DOP853_STEP_H
#define NGFMU_DOP853_STEP_H

#include "dop853.h"
#include "dop853_tableau.h"

#include <float.h>
#include <math.h>
#include <stddef.h>

typedef void (*Dop853NodePrepare)(double t0, double h, void *work);
typedef void (*Dop853NodeEval)(int node, double t, const double *y, double *dydt, void *work);

/* Step-size controller constants (Hairer's DOP853 defaults). */
#define DOP853_SAFE 0.9        /* safety factor */
#define DOP853_FAC1 0.333      /* h_new / h >= FAC1 */
#define DOP853_FAC2 6.0        /* h_new / h <= FAC2 */
#define DOP853_BETA 0.0        /* Lund stabilisation (0 = off, DOP853 default) */
#define DOP853_FACOLD_INIT 1.0e-4
#define DOP853_MAX_REJECTIONS 100 /* consecutive rejected trials in one call */
#define DOP853_NONFINITE_SHRINK (1.0 / 3.0) /* h factor after a NaN/Inf trial */

#define DOP853_NS DOP853_N_STAGES          /* 12 */
#define DOP853_NX DOP853_N_STAGES_EXTENDED /* 16 */

/* Inlined into each caller with a constant dimension where the caller has one, so the loops
 * over components unroll; zero coefficients of the tableau are skipped (a zero term adds
 * nothing, so the sums are the same bits as the full ones). */
#if defined(__GNUC__)
#define DOP853_INLINE static inline __attribute__((always_inline))
#else
#define DOP853_INLINE static inline
#endif
/* Complete unrolling turns the tests of the constant tableau into nothing and keeps the
 * sums in registers (both gcc and clang read this pragma). */
#if defined(__GNUC__)
#define DOP853_UNROLL _Pragma("GCC unroll 16")
#else
#define DOP853_UNROLL
#endif

/* num / sk without dividing by zero (sk == 0 only if atol == 0 and y == 0). */
DOP853_INLINE double dop853_scaled(double num, double sk)
{
    if (sk > 0.0) {
        return num / sk;
    }
    return num == 0.0 ? 0.0 : HUGE_VAL;
}

DOP853_INLINE int dop853_state_valid(const Dop853 *s)
{
    return s != NULL && s->n >= 1 && s->n <= DOP853_MAX_DIM && isfinite(s->rtol) &&
           s->rtol > 0.0 && isfinite(s->atol) && s->atol >= 0.0 && s->hmax > 0.0 &&
           isfinite(s->t) && isfinite(s->h) && s->h > 0.0;
}

/* ytmp = y + h * sum_{j < stage} A[stage][j] * K[j] */
DOP853_INLINE void stage_point(int n, const double *y, double h, const double *a,
                               double K[DOP853_NX][DOP853_MAX_DIM], int stage, double *ytmp)
{
    double acc[DOP853_MAX_DIM];
    int i, j;
    for (i = 0; i < n; ++i) {
        acc[i] = 0.0;
    }
    DOP853_UNROLL
    for (j = 0; j < stage; ++j) {
        const double c = a[j];
        if (c != 0.0) {
            for (i = 0; i < n; ++i) {
                acc[i] += c * K[j][i];
            }
        }
    }
    for (i = 0; i < n; ++i) {
        ytmp[i] = y[i] + h * acc[i];
    }
}

DOP853_INLINE int all_finite_n(int n, const double *v)
{
    int i, ok = 1;
    for (i = 0; i < n; ++i) {
        ok &= isfinite(v[i]) != 0;
    }
    return ok;
}

/* One accepted step (dop853_step's contract) with the dimension and the right-hand side as
 * parameters: called with a literal n and literal functions, it becomes a copy with the
 * loops unrolled and the right-hand side inlined. */
DOP853_INLINE Dop853Status dop853_step_n(Dop853 *s, Dop853NodePrepare prepare, Dop853NodeEval eval,
                                         void *work, const int n)
{
    double K[DOP853_NX][DOP853_MAX_DIM];
    double ytmp[DOP853_MAX_DIM], ynew[DOP853_MAX_DIM];
    const double facc1 = 1.0 / DOP853_FAC1, facc2 = 1.0 / DOP853_FAC2;
    double t, h;
    int i, j, k, rejected = 0, n_trials_rejected = 0, last_nonfinite = 0, clamped = 0;
    const double h_proposed = s->h;

    if (!all_finite_n(n, s->y) || !all_finite_n(n, s->f)) {
        return DOP853_NOT_FINITE;
    }
    t = s->t;
    h = fmin(s->h, s->hmax);
    s->last_rejected = 0;

    for (;;) {
        double t_new, err, err5 = 0.0, err3 = 0.0, deno, fac11, fac, hnew;
        int finite = 1;

        if (!(0.1 * h > fabs(t) * DBL_EPSILON)) {
            s->h = h;
            return last_nonfinite ? DOP853_NOT_FINITE : DOP853_STEP_TOO_SMALL;
        }
        t_new = t + h;
        clamped = t_new >= s->t_stop;
        if (clamped) {
            t_new = s->t_stop;
        }
        h = t_new - t; /* the step actually taken (as scipy) */
        if (!(h > 0.0) || !isfinite(t_new)) {
            s->h = h > 0.0 ? h : s->h;
            return last_nonfinite ? DOP853_NOT_FINITE : DOP853_STEP_TOO_SMALL;
        }

        /* the twelve stages (stage 0 = FSAL derivative) */
        prepare(t, h, work);
        for (i = 0; i < n; ++i) {
            K[0][i] = s->f[i];
        }
        DOP853_UNROLL
        for (k = 1; k < DOP853_NS; ++k) {
            stage_point(n, s->y, h, dop853_A[k], K, k, ytmp);
            eval(k, t + dop853_C[k] * h, ytmp, K[k], work);
            s->n_rhs++;
            if (!all_finite_n(n, K[k])) {
                finite = 0;
                break;
            }
        }
        if (finite) {
            stage_point(n, s->y, h, dop853_B, K, DOP853_NS, ynew);
            finite = all_finite_n(n, ynew);
        }

        if (finite) {
            /* combined 5th/3rd-order error estimate (E5[12] = E3[12] = 0) */
            double e5[DOP853_MAX_DIM], e3[DOP853_MAX_DIM];
            for (i = 0; i < n; ++i) {
                e5[i] = e3[i] = 0.0;
            }
            DOP853_UNROLL
            for (j = 0; j < DOP853_NS; ++j) {
                if (dop853_E5[j] != 0.0) {
                    for (i = 0; i < n; ++i) {
                        e5[i] += dop853_E5[j] * K[j][i];
                    }
                }
                if (dop853_E3[j] != 0.0) {
                    for (i = 0; i < n; ++i) {
                        e3[i] += dop853_E3[j] * K[j][i];
                    }
                }
            }
            for (i = 0; i < n; ++i) {
                const double sk = s->atol + s->rtol * fmax(fabs(s->y[i]), fabs(ynew[i]));
                const double a5 = dop853_scaled(e5[i], sk), a3 = dop853_scaled(e3[i], sk);
                err5 += a5 * a5;
                err3 += a3 * a3;
            }
            deno = err5 + 0.01 * err3;
            if (deno <= 0.0) {
                deno = 1.0;
            }
            err = h * err5 * sqrt(1.0 / ((double)n * deno));
            if (isnan(err)) {
                err = HUGE_VAL;
            }

            /* err^(1/8): the order of the estimate; DOP853_BETA = 0, so no Lund term */
            fac11 = sqrt(sqrt(sqrt(err)));
            fac = fmax(facc2, fmin(facc1, fac11 / DOP853_SAFE));
            hnew = h / fac;

            if (err <= 1.0) {
                /* accepted: FSAL derivative; the three extra dense stages are
                 * deferred to dop853_prepare_dense */
                eval(DOP853_NS, t_new, ynew, K[DOP853_NS], work);
                s->n_rhs++;
                finite = all_finite_n(n, K[DOP853_NS]);
                if (finite) {
                    for (i = 0; i < n; ++i) {
                        const double dy = ynew[i] - s->y[i];
                        const double bspl = h * K[0][i] - dy;
                        s->dense[0][i] = s->y[i];
                        s->dense[1][i] = dy;
                        s->dense[2][i] = bspl;
                        s->dense[3][i] = dy - h * K[DOP853_NS][i] - bspl;
                        s->y[i] = ynew[i];
                        s->f[i] = K[DOP853_NS][i];
                    }
                    DOP853_UNROLL
                    for (j = 0; j <= DOP853_NS; ++j) {
                        for (i = 0; i < n; ++i) {
                            s->k_stage[j][i] = K[j][i];
                        }
                    }
                    s->facold = fmax(err, 1.0e-4);
                    s->t_old = t;
                    s->t = t_new;
                    s->h_step = h;
                    hnew = fmin(hnew, s->hmax);
                    if (rejected) {
                        hnew = fmin(hnew, h);
                    } else if (clamped) {
                        /* shortened only to land on t_stop: what the error allowed stands */
                        hnew = fmax(hnew, fmin(h_proposed, s->hmax));
                    }
                    s->h = hnew;
                    s->has_dense = 1;
                    s->dense_ready = 0;
                    s->n_steps++;
                    return DOP853_OK;
                }
                /* non-finite FSAL derivative: treat as a non-finite trial */
            } else {
                /* rejected */
                hnew = h / fmin(facc1, fac11 / DOP853_SAFE);
                rejected = 1;
                last_nonfinite = 0;
                s->last_rejected = 1;
                s->n_rejected++;
                h = hnew;
                if (++n_trials_rejected >= DOP853_MAX_REJECTIONS) {
                    s->h = h;
                    return DOP853_TOO_MANY_REJECTIONS;
                }
                continue;
            }
        }

        /* a stage, the result or the FSAL derivative was NaN/Inf */
        rejected = 1;
        last_nonfinite = 1;
        s->last_rejected = 1;
        s->n_rejected++;
        h *= DOP853_NONFINITE_SHRINK;
        if (++n_trials_rejected >= DOP853_MAX_REJECTIONS) {
            s->h = h;
            return DOP853_NOT_FINITE;
        }
    }
}

/* The three extra stages and the 7th-order coefficients of the last accepted step
 * (dop853_prepare_dense's work, without its checks), as dop853_step_n. */
DOP853_INLINE void dop853_prepare_dense_n(Dop853 *s, Dop853NodePrepare prepare, Dop853NodeEval eval,
                                          void *work, const int n)
{
    double ytmp[DOP853_MAX_DIM], acc[4][DOP853_MAX_DIM];
    const double *y0 = s->dense[0]; /* start value of the step */
    const double h = s->h_step, t0 = s->t_old;
    int i, j, k;

    prepare(t0, h, work);
    DOP853_UNROLL
    for (k = DOP853_NS + 1; k < DOP853_NX; ++k) {
        stage_point(n, y0, h, dop853_A[k], s->k_stage, k, ytmp);
        eval(k, t0 + dop853_C[k] * h, ytmp, s->k_stage[k], work);
        s->n_rhs++;
    }
    DOP853_UNROLL
    for (k = 0; k < 4; ++k) {
        for (i = 0; i < n; ++i) {
            acc[k][i] = 0.0;
        }
    }
    DOP853_UNROLL
    for (j = 0; j < DOP853_NX; ++j) {
        DOP853_UNROLL
        for (k = 0; k < 4; ++k) {
            if (dop853_D[k][j] != 0.0) {
                for (i = 0; i < n; ++i) {
                    acc[k][i] += dop853_D[k][j] * s->k_stage[j][i];
                }
            }
        }
    }
    DOP853_UNROLL
    for (k = 0; k < 4; ++k) {
        for (i = 0; i < n; ++i) {
            s->dense[4 + k][i] = h * acc[k][i];
        }
    }
    s->dense_ready = 1;
}

#endif /* NGFMU_DOP853_STEP_H */
