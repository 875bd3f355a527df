/*
 * The firmware loop a user would flash, model-agnostic: compile with
 * -DMODEL_HEADER="<name>.h" and the glue header fw_glue.h of modelgen.firmware on the include
 * path, link with the generated <name>_model.c, <name>_controller.c, estimator.c and a HAL.
 *
 * Per tick: encoder counts -> coordinates, state estimate, controller step, saturation, drive,
 * log.  No heap, no recursion; all state lives in main's frame.
 */
#include <math.h>
#include <stdint.h>

#include "board.h"
#include "estimator.h"
#include "hal.h"

static const model_real fw_counts_per_unit[MODEL_NQ] = MODEL_COUNTS_PER_UNIT;
static const model_real fw_u_min[MODEL_NU] = MODEL_U_MIN;
static const model_real fw_u_max[MODEL_NU] = MODEL_U_MAX;

/* One control step: counts -> q -> estimate -> u (saturated, NaN -> 0); returns the mode.
 * Kept out of line so its worst-case stack and instruction count can be measured. */
__attribute__((noinline)) int fw_control_step(fw_estimator *est, model_controller *ctl,
                                              const int32_t counts[], model_real t,
                                              model_real u[], model_real xhat[])
{
    model_real q[MODEL_NQ];
    int i, mode;
    for (i = 0; i < MODEL_NQ; ++i) {
        q[i] = (model_real)counts[i] / fw_counts_per_unit[i];
    }
    fw_estimator_step(est, q, u, xhat); /* u still holds the input applied since last tick */
    mode = model_controller_step(ctl, xhat, t, u);
    for (i = 0; i < MODEL_NU; ++i) {
        model_real v = u[i] == u[i] ? u[i] : (model_real)0;
        u[i] = v < fw_u_min[i] ? fw_u_min[i] : (v > fw_u_max[i] ? fw_u_max[i] : v);
    }
    return mode;
}

int main(void)
{
    fw_estimator est;
    model_controller ctl;
    int32_t counts[MODEL_NQ];
    model_real u[MODEL_NU], xhat[MODEL_NX];
    long k;
    int i;

    hal_init();
    fw_estimator_init(&est);
    model_controller_init(&ctl);
    for (i = 0; i < MODEL_NU; ++i) {
        u[i] = (model_real)0;
    }
    while ((k = hal_wait_tick()) >= 0) {
        const model_real t = (model_real)k * (model_real)MODEL_DT;
        int mode;
        hal_read_encoders(counts);
#if defined(FW_REPLAY_RESTORE)
        hal_replay_restore(k, est.x, u); /* test hook: state of a recorded run, see hal.h */
#endif
        board_mark_begin();
        mode = fw_control_step(&est, &ctl, counts, t, u, xhat);
        board_mark_end();
        hal_write_actuator(u);
        hal_log(t, xhat, u, mode);
    }
    return 0;
}
