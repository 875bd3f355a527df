/* The README's example: a fixed-rate loop around the generated pendubot controller.
 * Build (from the repo root): gcc -std=c99 -Igenerated/pendubot examples/firmware_loop.c \
 *     generated/pendubot/pendubot_model.c generated/pendubot/pendubot_controller.c -lm */
#include <stdio.h>

#include "pendubot.h"

int main(void)
{
    pendubot_controller ctl;
    pendubot_real x[PENDUBOT_NX] = {-1.5707963267948966, 0.0, 0.0, 0.0}; /* hanging down */
    pendubot_real u[PENDUBOT_NU];
    const pendubot_real dt = 0.001;                  /* the model's sample time */
    int k, mode = PENDUBOT_MODE_SWINGUP;
    pendubot_controller_init(&ctl);
    for (k = 0; k < 5000; ++k) {
        /* firmware: x = read_sensors(); */
        mode = pendubot_controller_step(&ctl, x, (pendubot_real)k * dt, u);
        /* firmware: write_actuator(u[0]); wait_for_tick(); here the model stands in: */
        pendubot_rk4_step(x, u, dt);
    }
    printf("mode %d, theta1 %.4f, theta2 %.4f\n", mode, (double)x[0], (double)x[1]);
    return 0;
}
