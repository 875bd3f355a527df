/*
 * Linker script for QEMU's "mps2-an386" board (ARM MPS2 FPGA image AN386, Cortex-M4F).
 *
 * Memory map (checked with QEMU 7.2 `info mtree`):
 *   0x00000000 - 0x003FFFFF  SSRAM1, 4 MiB   ("flash": vector table, code, rodata, .data image)
 *   0x20000000 - 0x203FFFFF  SSRAM2/3, 4 MiB (RAM: .data, .bss, heap, stack)
 * The CPU boots from the vector table at 0x00000000 (VTOR reset value).
 *
 * Stack: the top __stack_size bytes of RAM (default 64 KiB; override with
 * -Wl,--defsym=__stack_size=N).  Heap: from the end of .bss (symbol `end`, which
 * newlib's rdimon _sbrk uses as the heap start) up to __HeapLimit (= __StackLimit);
 * the startup code copies __HeapLimit into rdimon's __heap_limit.
 */

ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 0x10000;

SECTIONS
{
    .text :
    {
        KEEP(*(.isr_vector))
        *(.text*)
        KEEP(*(.init))
        KEEP(*(.fini))
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH

    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > FLASH

    .preinit_array :
    {
        PROVIDE_HIDDEN(__preinit_array_start = .);
        KEEP(*(.preinit_array*))
        PROVIDE_HIDDEN(__preinit_array_end = .);
    } > FLASH
    .init_array :
    {
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array*))
        PROVIDE_HIDDEN(__init_array_end = .);
    } > FLASH
    .fini_array :
    {
        PROVIDE_HIDDEN(__fini_array_start = .);
        KEEP(*(SORT(.fini_array.*)))
        KEEP(*(.fini_array*))
        PROVIDE_HIDDEN(__fini_array_end = .);
    } > FLASH

    . = ALIGN(4);
    __data_load = .;

    .data : AT(__data_load)
    {
        . = ALIGN(4);
        __data_start = .;
        *(.data*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        __bss_start__ = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end__ = .;
    } > RAM

    . = ALIGN(8);
    PROVIDE(end = .);
    __HeapBase = .;

    __StackTop = ORIGIN(RAM) + LENGTH(RAM);
    __StackLimit = __StackTop - __stack_size;
    __HeapLimit = __StackLimit;
    ASSERT(__HeapBase <= __HeapLimit, "RAM overflow: .data + .bss + stack do not fit")
}
