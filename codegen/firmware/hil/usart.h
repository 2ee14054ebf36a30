/*
 * usart.h: polled driver of one STM32F4 USART (the emulated one of QEMU's
 * netduinoplus2 and the real peripheral). Hand-written, not generated.
 */
#ifndef HIL_USART_H
#define HIL_USART_H

#include <stddef.h>
#include <stdint.h>

/* USART1 (APB2; PA9 TX, PA10 RX on a real board): QEMU connects its first
 * -serial chardev to it. */
void usart_init(uint32_t pclk_hz, uint32_t baud);
int usart_rx_ready(void);            /* a received byte waits in DR */
uint8_t usart_rx(void);              /* the byte (call when ready) */
void usart_tx(const uint8_t* buf, size_t len);

#endif /* HIL_USART_H */
