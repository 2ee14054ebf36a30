/*
 * semihost.h: ARM semihosting (BKPT 0xAB on M-profile), the few calls the PIL
 * program needs: open/read/write/close files on the host, print a string and
 * exit with a status. QEMU serves them with
 *   -semihosting-config enable=on,target=native
 * File names are relative to the directory QEMU was started in.
 * Hand-written, not generated.
 */
#ifndef SEMIHOST_H
#define SEMIHOST_H

#include <stddef.h>

/* SYS_OPEN modes (ISO C fopen equivalents) */
#define SH_MODE_RB 1 /* "rb" */
#define SH_MODE_WB 5 /* "wb" */

int sh_open(const char* name, int mode);                 /* handle, or -1 */
int sh_close(int handle);                                /* 0 on success */
size_t sh_read(int handle, void* buf, size_t len);       /* bytes read */
size_t sh_write(int handle, const void* buf, size_t len); /* bytes written */
void sh_puts(const char* s);                             /* to QEMU's console */
void sh_put_uint(const char* label, unsigned long v);    /* "label<v>\n" */
void sh_exit(int code) __attribute__((noreturn));        /* ends QEMU with code */

#endif /* SEMIHOST_H */
