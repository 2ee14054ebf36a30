/*
 * usart.c: polled USART1 of the STM32F405. Hand-written, not generated.
 *
 * QEMU's model (hw/char/stm32f2xx_usart.c) takes a received byte only while
 * RXNE is clear, and writes each DR write straight to its chardev (TXE is
 * always set); it ignores BRR and the clocks. A real STM32F4 needs the clock
 * enables, the GPIO alternate functions of the pins and BRR from the bus clock:
 * they are set here as a board would need them (see the README's "real board"
 * notes), and cost nothing under QEMU.
 */
#include "usart.h"

#define RCC_AHB1ENR (*(volatile uint32_t*)0x40023830u)
#define RCC_APB2ENR (*(volatile uint32_t*)0x40023844u)
#define GPIOA_MODER (*(volatile uint32_t*)0x40020000u)
#define GPIOA_AFRH (*(volatile uint32_t*)0x40020024u)

#define USART1_BASE 0x40011000u
#define USART_SR (*(volatile uint32_t*)(USART1_BASE + 0x00u))
#define USART_DR (*(volatile uint32_t*)(USART1_BASE + 0x04u))
#define USART_BRR (*(volatile uint32_t*)(USART1_BASE + 0x08u))
#define USART_CR1 (*(volatile uint32_t*)(USART1_BASE + 0x0Cu))
#define SR_RXNE (1u << 5)
#define SR_TXE (1u << 7)
#define CR1_UE (1u << 13)
#define CR1_TE (1u << 3)
#define CR1_RE (1u << 2)

void usart_init(uint32_t pclk_hz, uint32_t baud)
{
    RCC_AHB1ENR |= 1u;        /* GPIOA clock */
    RCC_APB2ENR |= 1u << 4;   /* USART1 clock */
    /* PA9, PA10: alternate function 7 (USART1) */
    GPIOA_MODER = (GPIOA_MODER & ~((3u << 18) | (3u << 20))) | (2u << 18) | (2u << 20);
    GPIOA_AFRH = (GPIOA_AFRH & ~((0xFu << 4) | (0xFu << 8))) | (7u << 4) | (7u << 8);
    USART_BRR = (pclk_hz + baud / 2u) / baud; /* oversampling by 16: mantissa.fraction in one division */
    USART_CR1 = CR1_UE | CR1_TE | CR1_RE;
}

int usart_rx_ready(void)
{
    return (USART_SR & SR_RXNE) != 0u;
}

uint8_t usart_rx(void)
{
    return (uint8_t)(USART_DR & 0xFFu);
}

void usart_tx(const uint8_t* buf, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        while ((USART_SR & SR_TXE) == 0u) {
        }
        USART_DR = buf[i];
    }
}
