/*
 * semihost.c: ARM semihosting calls (see semihost.h). Each call puts the
 * operation number in r0 and a pointer to its argument block in r1, executes
 * BKPT 0xAB and finds the result in r0. Hand-written, not generated.
 */
#include "semihost.h"

#include <string.h>

#define SYS_OPEN 0x01
#define SYS_CLOSE 0x02
#define SYS_WRITE0 0x04
#define SYS_WRITE 0x05
#define SYS_READ 0x06
#define SYS_EXIT 0x18
#define SYS_EXIT_EXTENDED 0x20
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUNTIME_ERROR 0x20023u

static int sh_call(int op, void* arg)
{
    register int r0 __asm__("r0") = op;
    register void* r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

int sh_open(const char* name, int mode)
{
    unsigned long a[3];
    a[0] = (unsigned long)name;
    a[1] = (unsigned long)mode;
    a[2] = (unsigned long)strlen(name);
    return sh_call(SYS_OPEN, a);
}

int sh_close(int handle)
{
    unsigned long a[1];
    a[0] = (unsigned long)handle;
    return sh_call(SYS_CLOSE, a);
}

/* SYS_READ and SYS_WRITE return the number of bytes NOT transferred */
size_t sh_read(int handle, void* buf, size_t len)
{
    unsigned long a[3];
    int left;
    a[0] = (unsigned long)handle;
    a[1] = (unsigned long)buf;
    a[2] = (unsigned long)len;
    left = sh_call(SYS_READ, a);
    return (left < 0 || (size_t)left > len) ? 0u : len - (size_t)left;
}

size_t sh_write(int handle, const void* buf, size_t len)
{
    unsigned long a[3];
    int left;
    a[0] = (unsigned long)handle;
    a[1] = (unsigned long)buf;
    a[2] = (unsigned long)len;
    left = sh_call(SYS_WRITE, a);
    return (left < 0 || (size_t)left > len) ? 0u : len - (size_t)left;
}

void sh_puts(const char* s)
{
    sh_call(SYS_WRITE0, (void*)(unsigned long)s);
}

void sh_put_uint(const char* label, unsigned long v)
{
    char buf[24];
    int i = (int)sizeof buf - 1;
    buf[i--] = '\0';
    buf[i--] = '\n';
    do {
        buf[i--] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v && i >= 0);
    sh_puts(label);
    sh_puts(&buf[i + 1]);
}

void sh_exit(int code)
{
    /* SYS_EXIT_EXTENDED passes the exit code on; plain SYS_EXIT (32-bit ABI)
     * only tells success (QEMU exits 0) from failure (QEMU exits 1). */
    unsigned long a[2];
    a[0] = ADP_STOPPED_APPLICATION_EXIT;
    a[1] = (unsigned long)code;
    sh_call(SYS_EXIT_EXTENDED, a);
    sh_call(SYS_EXIT, (void*)(unsigned long)(code == 0 ? ADP_STOPPED_APPLICATION_EXIT : ADP_STOPPED_RUNTIME_ERROR));
    for (;;) {
    }
}
