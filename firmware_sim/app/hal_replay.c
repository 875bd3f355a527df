/*
 * Replay HAL (host): feeds recorded encoder counts to app.c, so the host build of the same
 * float code can be checked tick by tick against a Cortex-M4F run fed the same measurements.
 * The counts come from fw_replay_data.h (REPLAY_TICKS rows of MODEL_NQ counts, written by
 * modelgen.firmware); stdout: CSV t, estimate, input, mode.  With FW_REPLAY_RESTORE the data
 * also hold the recorded estimate and input per tick (replay_xhat, replay_u) and every tick
 * starts from the recorded estimate of the tick before and the recorded input history
 * (hal_replay_restore); the covariance is not restored (it evolves alike on both).
 */
#include <stdio.h>

#include "hal.h"
#include "fw_replay_data.h"

static long replay_tick = -1;

void hal_init(void) {}

long hal_wait_tick(void)
{
    return ++replay_tick < REPLAY_TICKS ? replay_tick : -1;
}

void hal_read_encoders(int32_t counts[])
{
    int i;
    for (i = 0; i < MODEL_NQ; ++i) {
        counts[i] = replay_counts[replay_tick][i];
    }
}

#if defined(FW_REPLAY_RESTORE)
void hal_replay_restore(long k, model_real x[], model_real u_hist[][MODEL_NU])
{
    int i, d;
    if (k <= 0) {
        return;
    }
    for (i = 0; i < MODEL_NX; ++i) {
        x[i] = replay_xhat[k - 1][i];
    }
    for (d = 0; d <= FW_DELAY_TICKS; ++d) {
        for (i = 0; i < MODEL_NU; ++i) {
            u_hist[d][i] = k - 1 - d >= 0 ? replay_u[k - 1 - d][i] : (model_real)0;
        }
    }
}
#endif

void hal_write_actuator(const model_real u[]) { (void)u; }

void hal_log(model_real t, const model_real xhat[], const model_real u[], int mode)
{
    int i;
    printf("%.9g", (double)t);
    for (i = 0; i < MODEL_NX; ++i) {
        printf(",%.9g", (double)xhat[i]);
    }
    for (i = 0; i < MODEL_NU; ++i) {
        printf(",%.9g", (double)u[i]);
    }
    printf(",%d\n", mode);
}
