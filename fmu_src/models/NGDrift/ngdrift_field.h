/* NGDrift's drift field from its parameters: shared by the Co-Simulation and the Model
 * Exchange glue. Include after fmu_model.h. */
#ifndef NGDRIFT_FIELD_H
#define NGDRIFT_FIELD_H

#include "drift_field.h"

/* The field of m11 ... m26 and the latitude in values. */
void ngdrift_field_from_values(const ModelValues *v, DriftField *field);

#endif
