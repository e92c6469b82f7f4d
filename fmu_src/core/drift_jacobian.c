#include "drift_jacobian.h"

void drift_torque_jacobian_apply(const DriftField *field, const double up[3], const double k[3],
                                 const double v[3], double out[3]) {
    const double c = k[0] * up[0] + k[1] * up[1] + k[2] * up[2];
    const double dc = v[0] * up[0] + v[1] * up[1] + v[2] * up[2];
    const double kk = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
    const double dkk = 2.0 * (k[0] * v[0] + k[1] * v[1] + k[2] * v[2]);
    double a, b, da, db;
    if (field->n_harmonics <= 2) {
        a = field->m11 - 2.0 * field->m12 * c, da = -2.0 * field->m12 * dc;
        b = field->m21 - 2.0 * field->m22 * c, db = -2.0 * field->m22 * dc;
    } else {
        /* A = sum alpha_j U_j(c), A' = sum alpha_j U_j'(c) by the recurrences
         * U_{j+1} = 2c U_j - U_{j-1} and U_{j+1}' = 2 U_j + 2c U_j' - U_{j-1}' */
        double u_prev = 0.0, u = 1.0, du_prev = 0.0, du = 0.0, slope_a = 0.0, slope_b = 0.0;
        a = b = 0.0;
        for (int j = 0; j < field->n_harmonics; j++) {
            a += field->alpha[j] * u, b += field->beta[j] * u;
            slope_a += field->alpha[j] * du, slope_b += field->beta[j] * du;
            const double u_next = 2.0 * c * u - u_prev, du_next = 2.0 * u + 2.0 * c * du - du_prev;
            u_prev = u, u = u_next, du_prev = du, du = du_next;
        }
        da = slope_a * dc, db = slope_b * dc;
    }
    const double up_x_k[3] = {up[1] * k[2] - up[2] * k[1], up[2] * k[0] - up[0] * k[2],
                              up[0] * k[1] - up[1] * k[0]};
    const double up_x_v[3] = {up[1] * v[2] - up[2] * v[1], up[2] * v[0] - up[0] * v[2],
                              up[0] * v[1] - up[1] * v[0]};
    /* product rule on a (up x k) + b (up |k|^2 - k c) */
    for (int i = 0; i < 3; i++)
        out[i] = da * up_x_k[i] + a * up_x_v[i] + db * (up[i] * kk - k[i] * c) +
                 b * (up[i] * dkk - v[i] * c - k[i] * dc);
}
