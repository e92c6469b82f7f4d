/*
 * The suspension torque of a non-contact gyroscope as a vector field on the unit
 * sphere (model.md section 2): dk/dtau = m(k, up(tau)), regular at the poles.
 * Plain functions of plain numbers.
 */
#ifndef DRIFT_FIELD_H
#define DRIFT_FIELD_H

typedef struct {
    double m11, m12, m21, m22; /* dimensionless drift coefficients */
    double sin_lat, cos_lat;   /* of the site latitude */
} DriftField;

void drift_field_init(DriftField *field, double m11, double m12, double m21, double m22, double latitude);

/* Local vertical in the inertial frame xi at dimensionless time tau. */
void drift_up(const DriftField *field, double tau, double up[3]);

/* m = (m11 - 2 m12 c)(up x k) + (m21 - 2 m22 c)(up |k|^2 - k c), c = k.up: on the unit
 * sphere the torque of model.md, and tangent to every sphere |k| = const. */
void drift_torque(const DriftField *field, const double up[3], const double k[3], double m[3]);

/* Right-hand side in the form the integrator takes; ctx is a const DriftField *. */
void drift_rhs(double tau, const double *k, double *dk_dtau, const void *ctx);

/* Axis geometry. */
void axis_from_angles(double rho, double sigma, double k[3]);
double axis_polar_distance(const double k[3]);
/* The azimuth atan2(k_y, k_x) on the branch nearest to reference; the reference
 * itself where the axis is on a pole and the azimuth is undefined. */
double axis_azimuth_near(const double k[3], double reference);
double great_circle_angle(const double a[3], const double b[3]);
void normalize3(double v[3]);

#endif
