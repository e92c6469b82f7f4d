/*
 * The suspension torque of a non-contact gyroscope as a vector field on the unit
 * sphere (model.md section 2): dk/dtau = m(k, up(tau)), regular at the poles.
 * Plain functions of plain numbers.
 */
#ifndef DRIFT_FIELD_H
#define DRIFT_FIELD_H

/* Harmonics of the torque in gamma (harmonics.md): m_i1 ... m_i6. */
#define DRIFT_HARMONICS 6

/* A moving base (moving-base.md): the vertical is the direction n = f/|f| of the specific
 * force f (inertial frame xi, m/s^2) and the torque scales with s = (|f|/g_ref)^exponent.
 * Over one field segment f is the quadratic f(tau) = f[0] + f[1] d + f[2] d^2/2,
 * d = tau - tau0 (f[1], f[2] are derivatives with respect to tau, not t). */
typedef struct {
    int on;          /* 0: the fixed base, up(tau) of the latitude */
    double tau0;
    double f[3][3];
    double g_ref;    /* m/s^2, > 0 */
    double exponent; /* force_exponent */
} DriftForce;

typedef struct {
    double m11, m12, m21, m22; /* dimensionless drift coefficients */
    double sin_lat, cos_lat;   /* of the site latitude */
    /* harmonics.md: A(c) = sum_j alpha[j-1] U_{j-1}(c), B(c) likewise with beta, where
     * alpha[j-1] = (-1)^(j+1) m_1j, beta[j-1] = (-1)^(j+1) m_2j. Used only when
     * n_harmonics > 2 (a higher coefficient is non-zero); up to 2 the torque is the
     * two-harmonic formula, bit for bit. */
    int n_harmonics;
    double alpha[DRIFT_HARMONICS], beta[DRIFT_HARMONICS];
    /* the same A and B in powers of c: A(c) = sum_k a_power[k] c^k (drift_field_set_harmonics) */
    double a_power[DRIFT_HARMONICS], b_power[DRIFT_HARMONICS];
    DriftForce force;
} DriftField;

/* The two-harmonic field (m_13 ... m_26 zero). */
void drift_field_init(DriftField *field, double m11, double m12, double m21, double m22, double latitude);
/* Sets every harmonic, m1[j-1] = m_1j and m2[j-1] = m_2j (j = 1 ... DRIFT_HARMONICS), of a
 * field made by drift_field_init; n_harmonics becomes the highest j with a non-zero
 * coefficient, at least 2. */
void drift_field_set_harmonics(DriftField *field, const double m1[DRIFT_HARMONICS], const double m2[DRIFT_HARMONICS]);
/* A(c) and B(c) of harmonics.md (drift_field_ab_inline). */
void drift_field_ab(const DriftField *field, double c, double *a, double *b);

/* Puts the field on a moving base with f over the segment from tau0 as in DriftForce
 * (f_poly[i] is the i-th derivative with respect to tau at tau0). drift_field_init and
 * drift_field_set_harmonics leave the base as it was (init: fixed). */
void drift_field_set_force(DriftField *field, double g_ref, double exponent, double tau0,
                           const double f_poly[3][3]);
/* The specific force at tau of a moving field (m/s^2). */
void drift_specific_force(const DriftField *field, double tau, double f[3]);

/* Local vertical in the inertial frame xi at dimensionless time tau (a moving field: the
 * direction of the specific force). */
void drift_up(const DriftField *field, double tau, double up[3]);

/* m = A(c)(up x k) + B(c)(up |k|^2 - k c), c = k.up (two harmonics: A = m11 - 2 m12 c,
 * B = m21 - 2 m22 c): on the unit sphere the torque of model.md and harmonics.md, and
 * tangent to every sphere |k| = const. */
void drift_torque(const DriftField *field, const double up[3], const double k[3], double m[3]);

/* Right-hand side in the form the integrator takes; ctx is a const DriftField *. */
void drift_rhs(double tau, const double *k, double *dk_dtau, const void *ctx);

/* A(c), B(c) for the integrator's stages (drift_field_ab): the polynomials of degree 5 in
 * powers of c by Estrin's scheme, (p0 + p1 c) + (c^2 (p2 + p3 c) + c^4 (p4 + p5 c)): three
 * multiplications and additions after c on a stage's critical path, where Clenshaw's
 * recurrence b_j = x_j + 2c b_{j+1} - b_{j+2} (drift_jacobian.c) chains six. It always runs
 * over all DRIFT_HARMONICS terms: the coefficients above n_harmonics are zero. In [-1, 1]
 * the power form loses at most sum_k |p_k| / |x_j| <= 70 (U_5 = 32 c^5 - 32 c^3 + 6 c) units
 * of rounding of a coefficient x_j to cancellation, ~1e-14 of the torque. */
static inline void drift_field_ab_inline(const DriftField *field, double c, double *a, double *b) {
    const double *p = field->a_power, *q = field->b_power;
    const double c2 = c * c, c4 = c2 * c2;
    *a = (p[0] + p[1] * c) + (c2 * (p[2] + p[3] * c) + c4 * (p[4] + p[5] * c));
    *b = (q[0] + q[1] * c) + (c2 * (q[2] + q[3] * c) + c4 * (q[4] + q[5] * c));
}

/* A(c) and B(c) of the torque: the two-harmonic formula (the bits of the original model),
 * else Clenshaw. */
static inline void drift_torque_factors(const DriftField *field, double c, double *a, double *b) {
    if (field->n_harmonics <= 2) {
        *a = field->m11 - 2.0 * field->m12 * c;
        *b = field->m21 - 2.0 * field->m22 * c;
    } else {
        drift_field_ab_inline(field, c, a, b);
    }
}

/* The fixed-base right-hand side for a given vertical (ux, uy, uz) = up(tau): drift_torque
 * written out on scalars (the same operations in the same order, so the same bits; drift_rhs
 * calls it with up(tau) of cos and sin of tau). */
static inline void drift_rhs_fixed(const DriftField *field, double ux, double uy, double uz, const double *k,
                                   double *dk_dtau) {
    const double x = k[0], y = k[1], z = k[2];
    const double c = x * ux + y * uy + z * uz;
    double a, b;
    drift_torque_factors(field, c, &a, &b);
    const double kk = x * x + y * y + z * z;
    dk_dtau[0] = a * (uy * z - uz * y) + b * (ux * kk - x * c);
    dk_dtau[1] = a * (uz * x - ux * z) + b * (uy * kk - y * c);
    dk_dtau[2] = a * (ux * y - uy * x) + b * (uz * kk - z * c);
}

/* Axis geometry. */
/* Where the continuous azimuth of a point comes from: explicitly (the initial azimuth, or
 * the last defined one while the axis is on a pole, where atan2 means nothing), or as
 * atan2(k_y, k_x) + 2 pi turns. Counting turns per step is a few comparisons, where
 * unwrapping each step's azimuth would cost an atan2. */
typedef struct {
    double xy[2];   /* k_x, k_y of the point */
    double turns;   /* whole turns, when not explicit */
    double sigma;   /* the azimuth itself, when explicit */
    int is_explicit;
} AzimuthAnchor;

/* The anchor of an explicit azimuth sigma at the point k (an initial axis). */
void azimuth_anchor_start(const double k[3], double sigma, AzimuthAnchor *a);
/* The anchor of point k whose azimuth is the one nearest to from's (axis_azimuth_near), for
 * points less than pi apart in azimuth: counting the turns is a few comparisons. */
void azimuth_anchor_next(const AzimuthAnchor *from, const double k[3], AzimuthAnchor *to);
/* The continuous azimuth at the anchor's point (one atan2, none when explicit). */
double azimuth_anchor_sigma(const AzimuthAnchor *a);

void axis_from_angles(double rho, double sigma, double k[3]);
double axis_polar_distance(const double k[3]);
/* The azimuth atan2(k_y, k_x) on the branch nearest to reference; the reference
 * itself where the axis is on a pole and the azimuth is undefined. */
double axis_azimuth_near(const double k[3], double reference);
double great_circle_angle(const double a[3], const double b[3]);
void normalize3(double v[3]);

#endif
