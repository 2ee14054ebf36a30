/*
 * counter.c: the instruction counter of the STM32F405 programs (PIL replay and
 * HIL firmware) under QEMU netduinoplus2. Hand-written, not generated.
 *
 * TIM2, a 32-bit timer, free-running with prescaler 0.
 * QEMU (7.2) clocks the STM32F4 timers at 1 GHz of its virtual clock, and with
 * `-icount shift=0` the virtual clock advances exactly 1 ns per executed
 * instruction and is exact at every device access, so TIM2 counts executed
 * instructions, the same on every run. pil_counter_nop100() checks this on
 * every run: 100 NOPs must count 100. Alternatives measured and rejected:
 * DWT CYCCNT is not modelled (reads 0); SysTick on the processor clock counts
 * 168 MHz ticks of the same virtual clock (169 for 1003 instructions), too
 * coarse; without -icount, TIM2 follows the host's wall clock.
 * These are instructions, not cycles: on the real Cortex-M4F most instructions
 * take one cycle; loads, taken branches, VDIV and VSQRT take more.
 */
#include <stdint.h>

#include "pil_io.h"

#define RCC_APB1ENR (*(volatile uint32_t*)0x40023840u)
#define TIM2_BASE 0x40000000u
#define TIM2_CR1 (*(volatile uint32_t*)(TIM2_BASE + 0x00u))
#define TIM2_EGR (*(volatile uint32_t*)(TIM2_BASE + 0x14u))
#define TIM2_CNT (*(volatile uint32_t*)(TIM2_BASE + 0x24u))
#define TIM2_PSC (*(volatile uint32_t*)(TIM2_BASE + 0x28u))
#define TIM2_ARR (*(volatile uint32_t*)(TIM2_BASE + 0x2Cu))

extern uint32_t stack_high_water(void); /* startup.c */

void pil_counter_start(void)
{
    RCC_APB1ENR |= 1u; /* TIM2 clock on (a real STM32 needs it; QEMU ignores it) */
    TIM2_CR1 = 0u;
    TIM2_PSC = 0u;
    TIM2_ARR = 0xFFFFFFFFu;
    TIM2_EGR = 1u; /* update event: load the prescaler, clear the count */
    TIM2_CR1 = 1u; /* count up */
}

uint32_t pil_counter(void)
{
    return TIM2_CNT;
}

uint32_t pil_counter_overhead(void)
{
    uint32_t c0 = pil_counter();
    uint32_t c1 = pil_counter();
    return c1 - c0;
}

uint32_t pil_counter_nop100(void)
{
    uint32_t c0, c1;
    c0 = pil_counter();
    __asm__ volatile(".rept 100\n\tnop\n\t.endr" ::: "memory");
    c1 = pil_counter();
    return (c1 - c0) - pil_counter_overhead();
}

uint32_t pil_stack_used(void)
{
    return stack_high_water();
}
