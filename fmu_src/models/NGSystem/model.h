/* NGSystem: the gyro and its compensator as one FMU. The state the FMI layer saves and
 * restores holds both parts whole (their values and their states), so an FMU state of
 * the system is as exact as the states of the separate FMUs. */
#ifndef NGSYSTEM_MODEL_H
#define NGSYSTEM_MODEL_H

#include "model_parts.h" /* generated: the parts' types, functions, slots and links */

typedef struct {
    PartValues values;
    NGDriftState ngdrift;
    NGCompensatorState ngcompensator;
} ModelState;

#endif
