/* Fixed-gain observer: see estimator.h. */
#include "estimator.h"

static const int fw_q_index[MODEL_NQ] = MODEL_Q_INDEX;
static const int fw_qd_index[MODEL_NQ] = MODEL_QD_INDEX;
static const model_real fw_alpha[MODEL_NQ] = FW_OBS_ALPHA;
static const model_real fw_beta[MODEL_NQ] = FW_OBS_BETA;
static const model_real fw_x_init[MODEL_NX] = FW_X_INIT;
#if MODEL_NZ > 0
static const int fw_z_index[MODEL_NZ] = MODEL_Z_INDEX;
#endif

void fw_estimator_init(fw_estimator *e)
{
    int i;
    for (i = 0; i < MODEL_NX; ++i) {
        e->x[i] = fw_x_init[i];
    }
    e->started = 0;
}

void fw_estimator_step(fw_estimator *e, const model_real q[], const model_real u_prev[],
                       model_real xhat[])
{
    int i;
#if FW_OBSERVER_MODEL || MODEL_NZ > 0
    {
        /* predict with the model over one tick from the input held since the last tick */
        model_real xp[MODEL_NX];
        const model_real h = (model_real)MODEL_DT / (model_real)FW_EST_SUBSTEPS;
        for (i = 0; i < MODEL_NX; ++i) {
            xp[i] = e->x[i];
        }
        if (e->started) {
            for (i = 0; i < FW_EST_SUBSTEPS; ++i) {
                model_rk4_step(xp, u_prev, h);
            }
        }
#if FW_OBSERVER_MODEL
        for (i = 0; i < MODEL_NX; ++i) {
            e->x[i] = xp[i];
        }
#else
        for (i = 0; i < MODEL_NZ; ++i) {
            e->x[fw_z_index[i]] = xp[fw_z_index[i]];
        }
#endif
    }
#else
    (void)u_prev;
#endif
    for (i = 0; i < MODEL_NQ; ++i) {
        const int iq = fw_q_index[i], iv = fw_qd_index[i];
        if (!e->started) {
            e->x[iq] = q[i];
            e->x[iv] = (model_real)0;
        } else {
#if FW_OBSERVER_MODEL
            const model_real pred = e->x[iq];
#else
            const model_real pred = e->x[iq] + (model_real)MODEL_DT * e->x[iv];
#endif
            const model_real r = q[i] - pred;
            e->x[iq] = pred + fw_alpha[i] * r;
            e->x[iv] += fw_beta[i] / (model_real)MODEL_DT * r;
        }
    }
    e->started = 1;
    for (i = 0; i < MODEL_NX; ++i) {
        xhat[i] = e->x[i];
    }
}
