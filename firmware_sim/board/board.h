/*
 * Board support for the emulated Cortex-M4F (QEMU mps2-an386).
 *
 * On the host build (no __ARM_ARCH) the markers are empty inline functions, so
 * the same source compiles for both.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>

#if defined(__ARM_ARCH)
/* One-instruction marker functions (startup.S).  The host-side instruction
 * counter (modelgen.firmware.icount.count_instructions) counts the instructions
 * executed between a call of board_mark_begin() and the next board_mark_end(). */
void board_mark_begin(void);
void board_mark_end(void);

/* Incremented by the default SysTick_Handler. */
extern volatile uint32_t board_ticks;

/* Start SysTick on the processor clock with the given reload value (24 bit). */
static inline void board_systick_start(uint32_t reload)
{
    volatile uint32_t *const syst = (volatile uint32_t *)0xE000E010u;
    syst[1] = reload & 0x00FFFFFFu; /* SYST_RVR */
    syst[2] = 0u;                   /* SYST_CVR */
    syst[0] = 7u;                   /* SYST_CSR: enable, tick interrupt, CPU clock */
}
#else
static inline void board_mark_begin(void) {}
static inline void board_mark_end(void) {}
#endif

#endif /* BOARD_H */
