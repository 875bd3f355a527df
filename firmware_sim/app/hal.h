/*
 * Hardware abstraction of the firmware application (app.c).
 *
 * A board provides these five functions; hal_sim.c simulates them (plant, encoders, actuator,
 * tick) and hal_replay.c feeds recorded encoder counts back in.  Sizes and the scalar type come
 * from the glue header fw_glue.h, which modelgen.firmware writes for each model.
 */
#ifndef FW_HAL_H
#define FW_HAL_H

#include <stdint.h>

#include "fw_glue.h"

/* Set up the board (clocks, encoders, actuator, log output). */
void hal_init(void);
/* Block until the next control tick; return its index, or -1 when the run is over. */
long hal_wait_tick(void);
/* Raw encoder counts, one per coordinate (MODEL_NQ), zero at the model's q = 0. */
void hal_read_encoders(int32_t counts[]);
/* Drive the actuators with u (MODEL_NU, already saturated). */
void hal_write_actuator(const model_real u[]);
/* Log one tick: time, the state estimate (MODEL_NX), the input (MODEL_NU) and the mode. */
void hal_log(model_real t, const model_real xhat[], const model_real u[], int mode);

#if defined(FW_REPLAY_RESTORE)
/* Test hook of hal_replay.c: before tick k > 0, overwrite the estimate x (MODEL_NX) and the
 * input history u_hist (u_hist[d]: the command of tick k - 1 - d) with what a recorded run
 * logged, so every tick is compared from the same starting point (no accumulation of libm
 * rounding differences in the estimate). */
void hal_replay_restore(long k, model_real x[], model_real u_hist[][MODEL_NU]);
#endif

#endif /* FW_HAL_H */
