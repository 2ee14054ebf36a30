/*
 * pil_target.c: the STM32F405 side of the PIL program (QEMU netduinoplus2).
 * Hand-written, not generated.
 *
 * Files: semihosting (the input record is read from, and the outputs written
 * to, files in the directory QEMU was started in).
 *
 * Instruction counter: counter.c (TIM2 under -icount shift=0).
 */
#include <stdint.h>

#include "pil_io.h"
#include "semihost.h"

int pil_open_read(const char* name)
{
    return sh_open(name, SH_MODE_RB);
}

int pil_open_write(const char* name)
{
    return sh_open(name, SH_MODE_WB);
}

size_t pil_read(int h, void* buf, size_t len)
{
    return sh_read(h, buf, len);
}

size_t pil_write(int h, const void* buf, size_t len)
{
    return sh_write(h, buf, len);
}

void pil_close(int h)
{
    (void)sh_close(h);
}

void pil_log(const char* msg)
{
    sh_puts(msg);
}

int main(void)
{
    int rc;
    pil_counter_start();
    rc = pil_replay("pil_in.bin", "pil_out.bin");
    if (rc == 0) sh_puts("PIL: done\n");
    return rc;
}
