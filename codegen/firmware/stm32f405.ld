/*
 * stm32f405.ld: memory map of the STM32F405 (QEMU netduinoplus2) for the PIL
 * test program. Hand-written, not generated.
 *
 *   FLASH 1 MB at 0x08000000 (QEMU aliases it at 0, where the core fetches the
 *         vector table after reset)
 *   SRAM  128 KB at 0x20000000 (.data, .bss, stack at the top)
 *   CCM   64 KB at 0x10000000 (core-coupled, data only; unused here)
 *
 * No heap: nothing may call malloc. There is deliberately no `end` symbol and
 * no _sbrk, so a library function that pulls in the allocator fails to link.
 */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
    CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

/* stack: the top of SRAM, growing down; its lowest address is _sstack */
_estack = ORIGIN(SRAM) + LENGTH(SRAM);
_stack_size = 16K;

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.glue_7 .glue_7t .vfp11_veneer .v4_bx)
        KEEP(*(.init)) KEEP(*(.fini))
    } > FLASH

    .rodata : ALIGN(4)
    {
        *(.rodata .rodata.*)
    } > FLASH

    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx : { __exidx_start = .; *(.ARM.exidx* .gnu.linkonce.armexidx.*); __exidx_end = .; } > FLASH

    /* initialised data: stored in flash after the code, copied to SRAM at reset */
    _sidata = LOADADDR(.data);
    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > SRAM AT > FLASH

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > SRAM

    /* the stack region, checked at link time to fit above .bss */
    .stack (NOLOAD) : ALIGN(8)
    {
        . = ALIGN(8);
        _sstack = .;
        . = . + _stack_size;
    } > SRAM
    ASSERT(_sstack + _stack_size <= _estack, "stack does not fit in SRAM")

    /DISCARD/ : { *(.note.GNU-stack) *(.gnu_debuglink) }
}
