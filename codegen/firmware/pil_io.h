/*
 * pil_io.h: what the PIL replay (pil_main.c) needs from its platform. Two
 * implementations: pil_target.c with counter.c (STM32F405 under QEMU: semihosting
 * files and the TIM2 counter) and pil_host.c (stdio; no counter), so that the target
 * and the host run the same replay code. Hand-written, not generated.
 */
#ifndef PIL_IO_H
#define PIL_IO_H

#include <stddef.h>
#include <stdint.h>

int pil_open_read(const char* name);   /* handle >= 0, or -1 */
int pil_open_write(const char* name);  /* handle >= 0, or -1 */
size_t pil_read(int h, void* buf, size_t len);
size_t pil_write(int h, const void* buf, size_t len);
void pil_close(int h);
void pil_log(const char* msg);

/* Free-running counter: on the target it advances by one per executed
 * instruction (see counter.c, started by pil_counter_start); 0 on the host. */
void pil_counter_start(void);
uint32_t pil_counter(void);
/* Instructions between two back-to-back pil_counter() reads, and the counter
 * difference across a block of exactly 100 NOPs minus that (should be 100). */
uint32_t pil_counter_overhead(void);
uint32_t pil_counter_nop100(void);
/* Stack bytes ever used (target: paint pattern; host: 0). */
uint32_t pil_stack_used(void);

/* The replay: reads the input record `in_name`, runs it through the
 * controller and writes `out_name`; 0 on success. */
int pil_replay(const char* in_name, const char* out_name);

#endif /* PIL_IO_H */
