/*
 * The Jacobian of the pole-regular drift torque (drift_field.h) in k, applied to a
 * direction: what Model Exchange importers ask for as directional derivatives.
 */
#ifndef DRIFT_JACOBIAN_H
#define DRIFT_JACOBIAN_H

#include "drift_field.h"

/* out = (D_k m)(k, up) v for m = drift_torque(field, up, k); k need not be a unit vector. */
void drift_torque_jacobian_apply(const DriftField *field, const double up[3], const double k[3],
                                 const double v[3], double out[3]);

#endif
