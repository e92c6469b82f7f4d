#include "drift_jacobian.h"

void drift_torque_jacobian_apply(const DriftField *field, const double up[3], const double k[3],
                                 const double v[3], double out[3]) {
    const double c = k[0] * up[0] + k[1] * up[1] + k[2] * up[2];
    const double dc = v[0] * up[0] + v[1] * up[1] + v[2] * up[2];
    const double kk = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
    const double dkk = 2.0 * (k[0] * v[0] + k[1] * v[1] + k[2] * v[2]);
    const double a = field->m11 - 2.0 * field->m12 * c, da = -2.0 * field->m12 * dc;
    const double b = field->m21 - 2.0 * field->m22 * c, db = -2.0 * field->m22 * dc;
    const double up_x_k[3] = {up[1] * k[2] - up[2] * k[1], up[2] * k[0] - up[0] * k[2],
                              up[0] * k[1] - up[1] * k[0]};
    const double up_x_v[3] = {up[1] * v[2] - up[2] * v[1], up[2] * v[0] - up[0] * v[2],
                              up[0] * v[1] - up[1] * v[0]};
    /* product rule on a (up x k) + b (up |k|^2 - k c) */
    for (int i = 0; i < 3; i++)
        out[i] = da * up_x_k[i] + a * up_x_v[i] + db * (up[i] * kk - k[i] * c) +
                 b * (up[i] * dkk - v[i] * c - k[i] * dc);
}
