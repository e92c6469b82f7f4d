#include "drift_field.h"

#include <math.h>

/* sum_j x[j] U_j(c) = sum_k p[k] c^k: U_j = 2c U_{j-1} - U_{j-2} in integer coefficients. */
static void chebyshev_to_powers(const double x[DRIFT_HARMONICS], double p[DRIFT_HARMONICS]) {
    double u[DRIFT_HARMONICS][DRIFT_HARMONICS] = {{0.0}};
    u[0][0] = 1.0;
    u[1][1] = 2.0;
    for (int j = 2; j < DRIFT_HARMONICS; j++)
        for (int k = 0; k < DRIFT_HARMONICS; k++)
            u[j][k] = (k > 0 ? 2.0 * u[j - 1][k - 1] : 0.0) - u[j - 2][k];
    for (int k = 0; k < DRIFT_HARMONICS; k++) {
        p[k] = 0.0;
        for (int j = 0; j < DRIFT_HARMONICS; j++) p[k] += x[j] * u[j][k];
    }
}

void drift_field_init(DriftField *field, double m11, double m12, double m21, double m22, double latitude) {
    field->m11 = m11;
    field->m12 = m12;
    field->m21 = m21;
    field->m22 = m22;
    field->sin_lat = sin(latitude);
    field->cos_lat = cos(latitude);
    field->n_harmonics = 2;
    field->force.on = 0;
    field->force.tau0 = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) field->force.f[i][j] = 0.0;
    field->force.g_ref = 1.0;
    field->force.exponent = 1.0;
    for (int j = 0; j < DRIFT_HARMONICS; j++) field->alpha[j] = field->beta[j] = 0.0;
    field->alpha[0] = m11;
    field->alpha[1] = -m12;
    field->beta[0] = m21;
    field->beta[1] = -m22;
    chebyshev_to_powers(field->alpha, field->a_power);
    chebyshev_to_powers(field->beta, field->b_power);
}

void drift_field_set_harmonics(DriftField *field, const double m1[DRIFT_HARMONICS], const double m2[DRIFT_HARMONICS]) {
    field->m11 = m1[0];
    field->m12 = m1[1];
    field->m21 = m2[0];
    field->m22 = m2[1];
    field->n_harmonics = 2;
    for (int j = 0; j < DRIFT_HARMONICS; j++) {
        const double sign = j % 2 == 0 ? 1.0 : -1.0;
        field->alpha[j] = sign * m1[j];
        field->beta[j] = sign * m2[j];
        if (j >= 2 && (m1[j] != 0.0 || m2[j] != 0.0)) field->n_harmonics = j + 1;
    }
    chebyshev_to_powers(field->alpha, field->a_power);
    chebyshev_to_powers(field->beta, field->b_power);
}

void drift_field_ab(const DriftField *field, double c, double *a, double *b) {
    drift_field_ab_inline(field, c, a, b);
}

void drift_field_set_force(DriftField *field, double g_ref, double exponent, double tau0,
                           const double f_poly[3][3]) {
    field->force.on = 1;
    field->force.tau0 = tau0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) field->force.f[i][j] = f_poly[i][j];
    field->force.g_ref = g_ref;
    field->force.exponent = exponent;
}

void drift_specific_force(const DriftField *field, double tau, double f[3]) {
    const double d = tau - field->force.tau0;
    const double (*p)[3] = field->force.f;
    for (int i = 0; i < 3; i++) f[i] = p[0][i] + d * (p[1][i] + 0.5 * d * p[2][i]);
}

/* n = f/|f| and the torque's scale (|f|/g_ref)^exponent (no pow for the default 1). */
static double force_direction(const DriftField *field, double tau, double n[3]) {
    drift_specific_force(field, tau, n);
    const double r = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int i = 0; i < 3; i++) n[i] /= r;
    const double ratio = r / field->force.g_ref;
    return field->force.exponent == 1.0 ? ratio : pow(ratio, field->force.exponent);
}

void drift_up(const DriftField *field, double tau, double up[3]) {
    if (field->force.on) {
        force_direction(field, tau, up);
        return;
    }
    up[0] = field->cos_lat * cos(tau);
    up[1] = field->cos_lat * sin(tau);
    up[2] = field->sin_lat;
}

void drift_torque(const DriftField *field, const double up[3], const double k[3], double m[3]) {
    const double c = k[0] * up[0] + k[1] * up[1] + k[2] * up[2];
    double a, b;
    drift_torque_factors(field, c, &a, &b);
    const double up_x_k[3] = {up[1] * k[2] - up[2] * k[1], up[2] * k[0] - up[0] * k[2],
                              up[0] * k[1] - up[1] * k[0]};
    /* up |k|^2 - k c = k x (up x k) equals up - k c on the sphere and stays tangent off it:
     * the literal up - k c makes |k| = 1 unstable near an attracting direction. */
    const double kk = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
    for (int i = 0; i < 3; i++) m[i] = a * up_x_k[i] + b * (up[i] * kk - k[i] * c);
}

static void moving_rhs(const DriftField *field, double tau, const double *k, double *dk_dtau) {
    double n[3];
    const double scale = force_direction(field, tau, n);
    drift_torque(field, n, k, dk_dtau);
    for (int i = 0; i < 3; i++) dk_dtau[i] *= scale;
}

void drift_rhs(double tau, const double *k, double *dk_dtau, const void *ctx) {
    const DriftField *field = (const DriftField *)ctx;
    if (field->force.on) {
        moving_rhs(field, tau, k, dk_dtau);
        return;
    }
    drift_rhs_fixed(field, field->cos_lat * cos(tau), field->cos_lat * sin(tau), field->sin_lat, k, dk_dtau);
}

void axis_from_angles(double rho, double sigma, double k[3]) {
    const double nu = sin(rho);
    k[0] = nu * cos(sigma);
    k[1] = nu * sin(sigma);
    k[2] = cos(rho);
}

double axis_polar_distance(const double k[3]) { return atan2(hypot(k[0], k[1]), k[2]); }

double axis_azimuth_near(const double k[3], double reference) {
    /* below this, atan2 of the rounding noise in k_x, k_y means nothing */
    if (hypot(k[0], k[1]) < 1e-14) return reference;
    const double two_pi = 6.283185307179586;
    const double offset = atan2(k[1], k[0]) - reference;
    return reference + (offset - two_pi * floor(offset / two_pi + 0.5));
}

#define TWO_PI 6.283185307179586

/* Below this x^2 + y^2 (as axis_azimuth_near's 1e-14) the azimuth is rounding noise. */
static int on_pole(const double k[2]) { return k[0] * k[0] + k[1] * k[1] < 1e-28; }

double azimuth_anchor_sigma(const AzimuthAnchor *a) {
    return a->is_explicit ? a->sigma : atan2(a->xy[1], a->xy[0]) + TWO_PI * a->turns;
}

/* +1 when the shorter way from a to b (in the xy-plane) crosses the negative x axis
 * counterclockwise (atan2 jumps from pi to -pi), -1 clockwise, else 0. atan2's branch cut
 * follows the sign bit of y. Steps turn the axis by far less than pi about xi3. */
static double branch_crossings(const double a[2], const double b[2]) {
    const int a_upper = !signbit(a[1]), b_upper = !signbit(b[1]);
    if (a_upper == b_upper) return 0.0;
    const double cross = a[0] * b[1] - a[1] * b[0];
    if (a_upper && cross > 0) return 1.0;
    if (!a_upper && cross < 0) return -1.0;
    return 0.0;
}

void azimuth_anchor_next(const AzimuthAnchor *from, const double k[3], AzimuthAnchor *to) {
    const double xy[2] = {k[0], k[1]};
    if (!from->is_explicit && !on_pole(xy)) {
        to->turns = from->turns + branch_crossings(from->xy, xy);
        to->is_explicit = 0;
    } else {
        const double sigma = axis_azimuth_near(k, azimuth_anchor_sigma(from));
        to->is_explicit = on_pole(xy);
        to->sigma = sigma;
        to->turns = to->is_explicit ? 0.0 : nearbyint((sigma - atan2(xy[1], xy[0])) / TWO_PI);
    }
    to->xy[0] = xy[0];
    to->xy[1] = xy[1];
}

void azimuth_anchor_start(const double k[3], double sigma, AzimuthAnchor *a) {
    a->xy[0] = k[0];
    a->xy[1] = k[1];
    a->turns = 0.0;
    a->sigma = sigma;
    a->is_explicit = 1;
}

double great_circle_angle(const double a[3], const double b[3]) {
    const double cross[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    return atan2(sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]), dot);
}

void normalize3(double v[3]) {
    const double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (n > 0) {
        v[0] /= n;
        v[1] /= n;
        v[2] /= n;
    }
}
