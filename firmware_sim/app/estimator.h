/*
 * State estimate from the measured coordinates only, with fixed gains per coordinate
 * (FW_OBS_ALPHA / FW_OBS_BETA from the glue header: a critically damped double pole at
 * exp(-wn dt) of the position/velocity error).
 *
 * FW_OBSERVER_MODEL 0: model-free alpha-beta observer (prediction q + dt v); states that are
 *   neither a coordinate nor its velocity (e.g. a motor current) are predicted open loop with
 *   the generated model from the last input.
 * FW_OBSERVER_MODEL 1: the whole state is predicted with the generated model
 *   (model_rk4_step, FW_EST_SUBSTEPS steps per tick, input held), then the coordinates and
 *   velocities are corrected with the same fixed gains from the position residual.
 */
#ifndef FW_ESTIMATOR_H
#define FW_ESTIMATOR_H

#include "fw_glue.h"

typedef struct {
    model_real x[MODEL_NX]; /* the estimate */
    int started;            /* 0 until the first measurement */
} fw_estimator;

void fw_estimator_init(fw_estimator *e);
/* Update with the measured coordinates q (MODEL_NQ) and the input applied since the last
 * tick; the estimate is written to xhat (MODEL_NX). */
void fw_estimator_step(fw_estimator *e, const model_real q[], const model_real u_prev[],
                       model_real xhat[]);

#endif /* FW_ESTIMATOR_H */
