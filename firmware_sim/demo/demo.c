/*
 * Demo for the toolchain harness: 1000 RK4 steps of a damped pendulum in float,
 *
 *     theta'' = -(g / l) sin(theta) - c theta'
 *
 * printing "step theta omega energy" with %.9g for each step.  Builds for the
 * host (gcc) and the Cortex-M4F (arm-none-eabi-gcc + firmware_sim/board).
 *
 * Defines: DEMO_STEPS (default 1000), DEMO_EXIT_CODE (main's return value, default 0).
 * One step (the first) is bracketed by board_mark_begin/board_mark_end for the
 * instruction counter.  No heap: everything lives on the stack or in statics.
 */
#include <math.h>
#include <stdio.h>

#include "board.h"

#ifndef DEMO_STEPS
#define DEMO_STEPS 1000
#endif
#ifndef DEMO_EXIT_CODE
#define DEMO_EXIT_CODE 0
#endif

typedef struct {
    float theta;
    float omega;
} pendulum_state;

static const float g_over_l = 9.81f / 0.5f;
static const float damping = 0.5f;

__attribute__((noinline)) void pendulum_deriv(const pendulum_state *x, pendulum_state *dx)
{
    dx->theta = x->omega;
    dx->omega = -g_over_l * sinf(x->theta) - damping * x->omega;
}

__attribute__((noinline)) void pendulum_rk4_step(pendulum_state *x, float dt)
{
    pendulum_state k1, k2, k3, k4, tmp;
    const float h2 = 0.5f * dt;

    pendulum_deriv(x, &k1);
    tmp.theta = x->theta + h2 * k1.theta;
    tmp.omega = x->omega + h2 * k1.omega;
    pendulum_deriv(&tmp, &k2);
    tmp.theta = x->theta + h2 * k2.theta;
    tmp.omega = x->omega + h2 * k2.omega;
    pendulum_deriv(&tmp, &k3);
    tmp.theta = x->theta + dt * k3.theta;
    tmp.omega = x->omega + dt * k3.omega;
    pendulum_deriv(&tmp, &k4);
    x->theta += (dt / 6.0f) * (k1.theta + 2.0f * k2.theta + 2.0f * k3.theta + k4.theta);
    x->omega += (dt / 6.0f) * (k1.omega + 2.0f * k2.omega + 2.0f * k3.omega + k4.omega);
}

static float pendulum_energy(const pendulum_state *x)
{
    return 0.5f * x->omega * x->omega + g_over_l * (1.0f - cosf(x->theta));
}

int main(void)
{
    pendulum_state x = {1.0f, 0.0f};
    const float dt = 0.01f;

    for (int k = 0; k < DEMO_STEPS; ++k) {
        if (k == 0) {
            board_mark_begin();
            pendulum_rk4_step(&x, dt);
            board_mark_end();
        } else {
            pendulum_rk4_step(&x, dt);
        }
        printf("%d %.9g %.9g %.9g\n", k + 1, (double)x.theta, (double)x.omega,
               (double)pendulum_energy(&x));
    }
    return DEMO_EXIT_CODE;
}
