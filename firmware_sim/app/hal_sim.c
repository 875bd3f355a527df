/*
 * Simulated HAL: closes the loop around app.c on the host or under QEMU.
 *
 * The plant is the generated model integrated with model_rk4_step, SIM_SUBSTEPS steps per
 * tick with the input held; encoders quantise every coordinate (floor of q * counts per unit,
 * MODEL_COUNTS_PER_UNIT), optionally with deterministic noise of SIM_NOISE_COUNTS counts
 * (std-dev, xorshift32 + sum of uniforms, never rand()); the actuator takes effect after
 * SIM_DELAY_TICKS ticks (0 or 1).  Each tick is logged as one CSV line (FW_CSV_HEADER):
 * t, the simulated state, the estimate, the input, the mode and the encoder counts.
 */
#include <math.h>
#include <stdio.h>

#include "hal.h"

static const model_real sim_x0[MODEL_NX] = SIM_X0;
static const model_real sim_counts_per_unit[MODEL_NQ] = MODEL_COUNTS_PER_UNIT;
static const int sim_q_index[MODEL_NQ] = MODEL_Q_INDEX;

static model_real sim_x[MODEL_NX];
static model_real sim_u[MODEL_NU];       /* applied to the plant now */
static model_real sim_u_next[MODEL_NU];  /* written, applied from the next tick (delay 1) */
static int32_t sim_counts[MODEL_NQ];
static long sim_tick = -1;
static uint32_t sim_rng = SIM_SEED;

#if defined(__ARM_ARCH)
static char sim_buf[4096];
#endif

static uint32_t sim_next(void)
{
    sim_rng ^= sim_rng << 13;
    sim_rng ^= sim_rng >> 17;
    sim_rng ^= sim_rng << 5;
    return sim_rng;
}

/* approximately standard normal: sum of 4 uniforms, centred and scaled */
static model_real sim_noise(void)
{
    int i;
    model_real s = (model_real)0;
    for (i = 0; i < 4; ++i) {
        s += (model_real)(sim_next() >> 8) * (model_real)(1.0 / 16777216.0);
    }
    return (s - (model_real)2) * (model_real)1.7320508;
}

void hal_init(void)
{
    int i;
#if defined(__ARM_ARCH)
    setvbuf(stdout, sim_buf, _IOFBF, sizeof sim_buf);
#endif
    for (i = 0; i < MODEL_NX; ++i) {
        sim_x[i] = sim_x0[i];
    }
    for (i = 0; i < MODEL_NU; ++i) {
        sim_u[i] = sim_u_next[i] = (model_real)0;
    }
    printf("%s\n", FW_CSV_HEADER);
}

long hal_wait_tick(void)
{
    int i;
    if (sim_tick >= 0) {
        const model_real h = (model_real)MODEL_DT / (model_real)SIM_SUBSTEPS;
        for (i = 0; i < SIM_SUBSTEPS; ++i) {
            model_rk4_step(sim_x, sim_u, h);
        }
    }
#if SIM_DELAY_TICKS > 0
    for (i = 0; i < MODEL_NU; ++i) {
        sim_u[i] = sim_u_next[i];
    }
#endif
    if (++sim_tick >= SIM_TICKS) {
        fflush(stdout);
        return -1;
    }
    return sim_tick;
}

void hal_read_encoders(int32_t counts[])
{
    int i;
    for (i = 0; i < MODEL_NQ; ++i) {
        model_real c = sim_x[sim_q_index[i]] * sim_counts_per_unit[i];
        if (SIM_NOISE_COUNTS > 0) {
            c += (model_real)SIM_NOISE_COUNTS * sim_noise();
        }
        counts[i] = (int32_t)floor((double)c);
        sim_counts[i] = counts[i];
    }
}

void hal_write_actuator(const model_real u[])
{
    int i;
    for (i = 0; i < MODEL_NU; ++i) {
        sim_u_next[i] = u[i];
#if SIM_DELAY_TICKS == 0
        sim_u[i] = u[i];
#endif
    }
}

void hal_log(model_real t, const model_real xhat[], const model_real u[], int mode)
{
    int i;
    printf("%.9g", (double)t);
    for (i = 0; i < MODEL_NX; ++i) {
        printf(",%.9g", (double)sim_x[i]);
    }
    for (i = 0; i < MODEL_NX; ++i) {
        printf(",%.9g", (double)xhat[i]);
    }
    for (i = 0; i < MODEL_NU; ++i) {
        printf(",%.9g", (double)u[i]);
    }
    printf(",%d", mode);
    for (i = 0; i < MODEL_NQ; ++i) {
        printf(",%ld", (long)sim_counts[i]);
    }
    printf("\n");
}
