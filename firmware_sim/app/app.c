/*
 * The firmware loop a user would flash, model-agnostic: compile with
 * -DMODEL_HEADER="<name>.h" and the glue header fw_glue.h of modelgen.firmware on the include
 * path, link with the generated <name>_model.c, <name>_estimator.c, <name>_controller.c and a
 * HAL.
 *
 * Per tick: encoder counts -> coordinates -> measured outputs y, the generated extended Kalman
 * filter (predicting with the input that was applied to the plant over the last tick, i.e.
 * FW_DELAY_TICKS + 1 ticks after it was commanded), the estimate predicted FW_DELAY_TICKS ticks
 * ahead with the commands still in flight (the state the new command will act on; the
 * generated <name>_estimator_predict), controller step, saturation, drive, log.  No heap, no recursion; all state lives in main's frame.
 */
#include <math.h>
#include <stdint.h>

#include "board.h"
#include "hal.h"

static const model_real fw_counts_per_unit[MODEL_NQ] = MODEL_COUNTS_PER_UNIT;
static const int fw_q_index[MODEL_NQ] = MODEL_Q_INDEX;
static const int fw_y_coordinate[MODEL_NY] = MODEL_Y_COORDINATE;
static const model_real fw_u_min[MODEL_NU] = MODEL_U_MIN;
static const model_real fw_u_max[MODEL_NU] = MODEL_U_MAX;

/* Encoder counts -> coordinates, at the centre of the count (the HAL floors). */
static void fw_coordinates(const int32_t counts[], model_real q[])
{
    int i;
    for (i = 0; i < MODEL_NQ; ++i) {
        q[i] = ((model_real)counts[i] + (model_real)0.5) / fw_counts_per_unit[i];
    }
}

/* The first tick: the estimate starts at the measured coordinates, everything else 0. */
static void fw_estimator_start(model_estimator *est, const int32_t counts[])
{
    model_real q[MODEL_NQ], x0[MODEL_NX];
    int i;
    fw_coordinates(counts, q);
    for (i = 0; i < MODEL_NX; ++i) {
        x0[i] = (model_real)0;
    }
    for (i = 0; i < MODEL_NQ; ++i) {
        x0[fw_q_index[i]] = q[i];
    }
    model_estimator_init(est, x0);
}

/*
 * One control step: counts -> y -> estimate (xhat) -> u (saturated, NaN -> 0); returns the
 * mode.  u_hist[d] holds the command of d + 1 ticks ago; it is shifted here.  Kept out of line
 * so its worst-case stack and instruction count can be measured.
 */
__attribute__((noinline)) int fw_control_step(model_estimator *est, model_controller *ctl,
                                              const int32_t counts[], model_real t,
                                              model_real u_hist[][MODEL_NU], model_real u[],
                                              model_real xhat[])
{
    model_real q[MODEL_NQ], y[MODEL_NY];
    int i, mode;
#if FW_DELAY_TICKS > 0
    model_real xc[MODEL_NX];
#else
    model_real *const xc = xhat;
#endif
    fw_coordinates(counts, q);
    for (i = 0; i < MODEL_NY; ++i) {
        y[i] = q[fw_y_coordinate[i]];
    }
    /* the input applied to the plant over the last tick */
    model_estimator_step(est, y, u_hist[FW_DELAY_TICKS], xhat);
#if FW_DELAY_TICKS > 0
    /* the commands still in flight move the plant on before the new one takes effect */
    (void)model_estimator_predict(xhat, &u_hist[0][0], FW_DELAY_TICKS, xc);
    t += (model_real)FW_DELAY_TICKS * (model_real)MODEL_DT;
#endif
    mode = model_controller_step(ctl, xc, t, u);
    for (i = 0; i < MODEL_NU; ++i) {
        model_real v = u[i] == u[i] ? u[i] : (model_real)0;
        u[i] = v < fw_u_min[i] ? fw_u_min[i] : (v > fw_u_max[i] ? fw_u_max[i] : v);
    }
    model_command_push(&u_hist[0][0], FW_DELAY_TICKS, u);
    return mode;
}

int main(void)
{
    model_estimator est;
    model_controller ctl;
    int32_t counts[MODEL_NQ];
    model_real u_hist[FW_DELAY_TICKS + 1][MODEL_NU];
    model_real u[MODEL_NU], xhat[MODEL_NX];
    long k;
    int i, d;

    hal_init();
    model_controller_init(&ctl);
    for (d = 0; d <= FW_DELAY_TICKS; ++d) {
        for (i = 0; i < MODEL_NU; ++i) {
            u_hist[d][i] = (model_real)0;
        }
    }
    while ((k = hal_wait_tick()) >= 0) {
        const model_real t = (model_real)k * (model_real)MODEL_DT;
        int mode;
        hal_read_encoders(counts);
        if (k == 0) {
            fw_estimator_start(&est, counts);
        }
#if defined(FW_REPLAY_RESTORE)
        hal_replay_restore(k, est.x, u_hist); /* test hook: state of a recorded run, see hal.h */
#endif
        board_mark_begin();
        mode = fw_control_step(&est, &ctl, counts, t, u_hist, u, xhat);
        board_mark_end();
        hal_write_actuator(u);
        hal_log(t, xhat, u, mode);
    }
    return 0;
}
