/*
 * Startup code for the Cortex-M4F on QEMU "mps2-an386" (see mps2_an386.ld).
 *
 * Reset_Handler: enables the FPU (CPACR CP10/CP11 full access) before anything
 * else, copies .data from its load image, zeroes .bss, tells newlib's rdimon
 * the heap limit, opens the semihosting stdio handles, runs constructors and
 * calls main(); main's return value goes to exit(), which newlib/rdimon turns
 * into a semihosting SYS_EXIT(_EXTENDED) so QEMU terminates with that code.
 *
 * Any fault or unexpected interrupt prints "board: fault" (SYS_WRITE0, which
 * QEMU sends to its stderr) and exits with code 1, so QEMU never hangs on a fault.
 *
 * board_mark_begin / board_mark_end: one-instruction (bx lr) marker functions
 * whose addresses the host-side instruction counter looks for.
 */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

    .section .isr_vector, "a", %progbits
    .align 2
    .global __isr_vector
__isr_vector:
    .word __StackTop            /* initial main stack pointer */
    .word Reset_Handler
    .word Fault_Handler         /* NMI */
    .word Fault_Handler         /* HardFault */
    .word Fault_Handler         /* MemManage */
    .word Fault_Handler         /* BusFault */
    .word Fault_Handler         /* UsageFault */
    .word 0, 0, 0, 0
    .word Fault_Handler         /* SVCall */
    .word Fault_Handler         /* DebugMonitor */
    .word 0
    .word Fault_Handler         /* PendSV */
    .word SysTick_Handler
    .rept 32                    /* external interrupts: none used */
    .word Fault_Handler
    .endr

    .text
    .align 2
    .global Reset_Handler
    .type Reset_Handler, %function
    .thumb_func
Reset_Handler:
    /* 1. FPU on: CPACR |= 0xF << 20, then barriers before any FP instruction. */
    ldr   r0, =0xE000ED88
    ldr   r1, [r0]
    orr   r1, r1, #(0xF << 20)
    str   r1, [r0]
    dsb
    isb

    /* 2. Copy .data. */
    ldr   r0, =__data_load
    ldr   r1, =__data_start
    ldr   r2, =__data_end
1:  cmp   r1, r2
    bhs   2f
    ldr   r3, [r0], #4
    str   r3, [r1], #4
    b     1b
2:
    /* 3. Zero .bss. */
    ldr   r1, =__bss_start__
    ldr   r2, =__bss_end__
    movs  r3, #0
3:  cmp   r1, r2
    bhs   4f
    str   r3, [r1], #4
    b     3b
4:
    /* 4. Heap limit for rdimon's _sbrk (heap starts at `end`). */
    ldr   r0, =__heap_limit
    ldr   r1, =__HeapLimit
    str   r1, [r0]

    /* 5. newlib: semihosting stdio, constructors, main, exit. */
    bl    initialise_monitor_handles
    bl    __libc_init_array
    movs  r0, #0
    movs  r1, #0
    bl    main
    bl    exit
5:  b     5b
    .size Reset_Handler, . - Reset_Handler

    /* Fault / unexpected exception: report and leave QEMU with status 1. */
    .align 2
    .global Fault_Handler
    .type Fault_Handler, %function
    .thumb_func
Fault_Handler:
    ldr   r1, =fault_msg
    movs  r0, #0x04             /* SYS_WRITE0 */
    bkpt  0xAB
    ldr   r1, =0x20023          /* ADP_Stopped_RunTimeErrorUnknown */
    movs  r0, #0x18             /* SYS_EXIT */
    bkpt  0xAB
6:  b     6b
    .size Fault_Handler, . - Fault_Handler

    /* SysTick: counts ticks in board_ticks (weak, a program may replace it). */
    .align 2
    .weak SysTick_Handler
    .type SysTick_Handler, %function
    .thumb_func
SysTick_Handler:
    ldr   r0, =board_ticks
    ldr   r1, [r0]
    adds  r1, r1, #1
    str   r1, [r0]
    bx    lr
    .size SysTick_Handler, . - SysTick_Handler

    /* Instruction-count markers (exactly one instruction each). */
    .section .text.board_mark_begin, "ax", %progbits
    .align 2
    .global board_mark_begin
    .type board_mark_begin, %function
    .thumb_func
board_mark_begin:
    bx    lr
    .size board_mark_begin, . - board_mark_begin

    .section .text.board_mark_end, "ax", %progbits
    .align 2
    .global board_mark_end
    .type board_mark_end, %function
    .thumb_func
board_mark_end:
    bx    lr
    .size board_mark_end, . - board_mark_end

    /* newlib's __libc_init_array calls _init; we link with -nostartfiles. */
    .text
    .align 2
    .global _init
    .global _fini
    .type _init, %function
    .type _fini, %function
    .thumb_func
_init:
    .thumb_func
_fini:
    bx    lr

    .section .rodata
fault_msg:
    .asciz "board: fault\n"

    .section .bss
    .align 2
    .global board_ticks
board_ticks:
    .space 4
