/*
 * Plain-array entry points to fmu_src/core/second_approximation.c (method 3 of the
 * compensator) for tests/test_second_approximation_c.py: ctypes needs no struct layout.
 *
 * A case is SA_SHIM_CASE doubles: m11, m12, m21, m22, latitude, rho0, sigma0, tolerance.
 * An output row is SA_SHIM_WIDTH doubles: k[0..2], sigma, status (Dop853Status).
 *
 * The state functions take the SecondApproximation as an opaque buffer of
 * sa_shim_state_size() bytes, so that the test can copy it (memcpy-safety).
 *
 * Built with -DSA_SHIM_MAIN it is a driver (for the sanitizer builds): it reads from the
 * file argv[1], whitespace-separated, records "n case[8] tau[n]" (n >= 1) and prints one
 * output row per tau (%.17g).
 */
#include <math.h>
#include <string.h>

#include "compensation.h"

#define SA_SHIM_CASE 8
#define SA_SHIM_WIDTH 5

int sa_shim_width(void);
int sa_shim_state_size(void);
int sa_shim_init(void *state, const double *c);
int sa_shim_axis(void *state, double tau, double *row);
int sa_shim_run(const double *c, int n, const double *tau, double *out);

int sa_shim_width(void) { return SA_SHIM_WIDTH; }

int sa_shim_state_size(void) { return (int)sizeof(SecondApproximation); }

int sa_shim_init(void *state, const double *c) {
    const DriftEstimate p = {c[0], c[1], c[2], c[3], c[4], c[5], c[6], {0}, {0}};
    SecondApproximation sa;
    const Dop853Status status = second_approximation_init(&sa, &p, c[7]);
    memcpy(state, &sa, sizeof sa);
    return (int)status;
}

/* One prediction; the state is copied in and out, so that the buffer need not be aligned. */
int sa_shim_axis(void *state, double tau, double *row) {
    SecondApproximation sa;
    memcpy(&sa, state, sizeof sa);
    double sigma = 0.0;
    const Dop853Status status = second_approximation_axis(&sa, tau, row, &sigma);
    memcpy(state, &sa, sizeof sa);
    row[3] = sigma;
    row[4] = (double)status;
    return (int)status;
}

/* init + one prediction per tau (in order); returns the init status. On failure the
 * rows hold NaN and the status. */
int sa_shim_run(const double *c, int n, const double *tau, double *out) {
    const DriftEstimate p = {c[0], c[1], c[2], c[3], c[4], c[5], c[6], {0}, {0}};
    SecondApproximation sa;
    const Dop853Status init = second_approximation_init(&sa, &p, c[7]);
    for (int i = 0; i < n; i++) {
        double *row = out + SA_SHIM_WIDTH * i;
        double sigma = 0.0;
        Dop853Status status = init;
        row[0] = row[1] = row[2] = (double)NAN;
        if (init == DOP853_OK) status = second_approximation_axis(&sa, tau[i], row, &sigma);
        row[3] = status == DOP853_OK ? sigma : (double)NAN;
        row[4] = (double)status;
    }
    return (int)init;
}

#ifdef SA_SHIM_MAIN
#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s CASES_FILE\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    int records = 0;
    for (;;) {
        double count;
        if (fscanf(f, "%lf", &count) != 1) break;
        const int n = (int)count;
        double c[SA_SHIM_CASE];
        int got = 0;
        while (got < SA_SHIM_CASE && fscanf(f, "%lf", &c[got]) == 1) got++;
        double *tau = n >= 1 ? malloc((size_t)n * sizeof *tau) : NULL;
        double *out = n >= 1 ? malloc((size_t)n * SA_SHIM_WIDTH * sizeof *out) : NULL;
        int ok = got == SA_SHIM_CASE && tau != NULL && out != NULL;
        for (int i = 0; ok && i < n; i++) ok = fscanf(f, "%lf", &tau[i]) == 1;
        if (!ok) {
            fprintf(stderr, "record %d: malformed\n", records);
            free(tau);
            free(out);
            fclose(f);
            return 2;
        }
        sa_shim_run(c, n, tau, out);
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < SA_SHIM_WIDTH; j++) printf(j ? " %.17g" : "%.17g", out[SA_SHIM_WIDTH * i + j]);
            printf("\n");
        }
        free(tau);
        free(out);
        records++;
    }
    fclose(f);
    fprintf(stderr, "%d records\n", records);
    return 0;
}
#endif
