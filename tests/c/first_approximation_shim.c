/*
 * Plain-array entry points to fmu_src/core/first_approximation.c for
 * tests/test_first_approximation_c.py (ctypes needs no struct layouts this way).
 *
 * A point is 8 doubles: m11, m12, m21, m22, latitude, rho0, sigma0, tau.
 * A result is FA_SHIM_WIDTH doubles:
 *   0-2   mu-bar, nu-bar, sigma-bar                 (first_approximation_eval)
 *   3-6   k[0..2], sigma of method 1                (first_approximation_axis)
 *   7-10  k[0..2], sigma of method 2                (improved_first_approximation_axis)
 *   11    its return value (1: the regular pole limit was used)
 *   12    first_approximation_regime
 *   13    first_approximation_mu_star
 *   14    on_pole of the initialised FirstApproximation
 *
 * Built with -DFA_SHIM_MAIN it is a driver (for the sanitizer builds): it reads points,
 * whitespace-separated, from the file argv[1] and prints one result per line (%.17g).
 */
#include "compensation.h"

#define FA_SHIM_WIDTH 15

int fa_shim_width(void);
void fa_shim_batch(int n, const double *points, double *out);

int fa_shim_width(void) { return FA_SHIM_WIDTH; }

void fa_shim_batch(int n, const double *points, double *out) {
    for (int i = 0; i < n; i++) {
        const double *pt = points + 8 * i;
        double *r = out + FA_SHIM_WIDTH * i;
        const DriftEstimate p = {pt[0], pt[1], pt[2], pt[3], pt[4], pt[5], pt[6], {0}, {0}};
        const double tau = pt[7];
        FirstApproximation fa;
        first_approximation_init(&fa, &p);
        first_approximation_eval(&fa, tau, &r[0], &r[1], &r[2]);
        first_approximation_axis(&fa, tau, &r[3], &r[6]);
        r[11] = improved_first_approximation_axis(&fa, tau, &r[7], &r[10]);
        r[12] = first_approximation_regime(&fa);
        r[13] = first_approximation_mu_star(&fa);
        r[14] = fa.on_pole;
    }
}

#ifdef FA_SHIM_MAIN
#include <stdio.h>

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s POINTS_FILE\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    double pt[8], r[FA_SHIM_WIDTH];
    int count = 0;
    for (;;) {
        int got = 0;
        while (got < 8 && fscanf(f, "%lf", &pt[got]) == 1) got++;
        if (got == 0) break;
        if (got != 8) {
            fprintf(stderr, "point %d: %d numbers, expected 8\n", count, got);
            fclose(f);
            return 2;
        }
        fa_shim_batch(1, pt, r);
        for (int j = 0; j < FA_SHIM_WIDTH; j++) printf(j ? " %.17g" : "%.17g", r[j]);
        printf("\n");
        count++;
    }
    fclose(f);
    fprintf(stderr, "%d points\n", count);
    return 0;
}
#endif
