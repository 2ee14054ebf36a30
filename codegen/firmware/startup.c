/*
 * startup.c: reset and vector table for the STM32F405 (Cortex-M4F) PIL test
 * program. Hand-written, not generated.
 *
 * At reset the core loads SP from word 0 of the vector table and jumps to
 * Reset_Handler (word 1). Reset_Handler
 *   1. enables the FPU (CPACR: full access to CP10 and CP11) before any
 *      floating-point instruction can run,
 *   2. copies .data from flash to SRAM and zeroes .bss,
 *   3. paints the unused stack with a pattern, so that the PIL report can
 *      give the stack high-water mark measured on the target,
 *   4. calls main() and ends the emulation through semihosting with its
 *      return value.
 * Faults print a message and end the emulation with status 3.
 */
#include <stdint.h>

#include "semihost.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _sstack, _estack;
extern int main(void);

#define STACK_PAINT 0xA5A5A5A5u
#define SCB_CPACR (*(volatile uint32_t*)0xE000ED88u)

void Reset_Handler(void);
void Fault_Handler(void);
void Default_Handler(void);

void Reset_Handler(void)
{
    uint32_t *src, *dst;
    uint32_t sp;

    /* 1. FPU: CP10 and CP11 full access, then wait for it to take effect */
    SCB_CPACR |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb" ::: "memory");

    /* 2. C runtime: initialised data and zeroed data */
    for (src = &_sidata, dst = &_sdata; dst < &_edata;) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0u;

    /* 3. paint the stack below the current frame (64 bytes of margin) */
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (dst = &_sstack; (uint32_t)dst < sp - 64u;) *dst++ = STACK_PAINT;

    /* 4. run and report */
    sh_exit(main());
}

/* Bytes of stack ever used: from the top down to the lowest word that is no
 * longer the paint pattern. */
uint32_t stack_high_water(void);
uint32_t stack_high_water(void)
{
    const uint32_t* p = &_sstack;
    while (p < &_estack && *p == STACK_PAINT) ++p;
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)p);
}

void Fault_Handler(void)
{
    sh_puts("PIL: fault (HardFault/MemManage/BusFault/UsageFault)\n");
    sh_exit(3);
}

void Default_Handler(void)
{
    sh_puts("PIL: unexpected interrupt\n");
    sh_exit(3);
}

/* Cortex-M core vectors, as words so that the stack top (a data address) can
 * stand beside the handlers in ISO C. The program enables no peripheral
 * interrupt, so the table ends after SysTick. */
#define VEC(fn) ((uint32_t)(uintptr_t)(fn))
__attribute__((section(".isr_vector"), used))
static const uint32_t vector_table[16] = {
    VEC(&_estack),         /* initial stack pointer */
    VEC(Reset_Handler),    /* reset */
    VEC(Default_Handler),  /* NMI */
    VEC(Fault_Handler),    /* HardFault */
    VEC(Fault_Handler),    /* MemManage */
    VEC(Fault_Handler),    /* BusFault */
    VEC(Fault_Handler),    /* UsageFault (e.g. an FPU instruction with the FPU off) */
    0u, 0u, 0u, 0u,        /* reserved */
    VEC(Default_Handler),  /* SVCall */
    VEC(Default_Handler),  /* debug monitor */
    0u,                    /* reserved */
    VEC(Default_Handler),  /* PendSV */
    VEC(Default_Handler),  /* SysTick */
};
