/*
 * pil_host.c: the host side of the PIL replay: the same pil_main.c on stdio,
 * built with the host compiler against the host float build of the generated
 * controller (glibc libm). Usage: pil_host IN OUT. No instruction counter.
 * Hand-written, not generated.
 */
#include <stdio.h>

#include "pil_io.h"

#define MAX_FILES 4
static FILE* files[MAX_FILES];

static int put_file(FILE* f)
{
    int i;
    if (!f) return -1;
    for (i = 0; i < MAX_FILES; ++i) {
        if (!files[i]) {
            files[i] = f;
            return i;
        }
    }
    fclose(f);
    return -1;
}

int pil_open_read(const char* name) { return put_file(fopen(name, "rb")); }
int pil_open_write(const char* name) { return put_file(fopen(name, "wb")); }
size_t pil_read(int h, void* buf, size_t len) { return fread(buf, 1, len, files[h]); }
size_t pil_write(int h, const void* buf, size_t len) { return fwrite(buf, 1, len, files[h]); }

void pil_close(int h)
{
    if (files[h]) fclose(files[h]);
    files[h] = NULL;
}

void pil_log(const char* msg) { fputs(msg, stderr); }
uint32_t pil_counter(void) { return 0u; }
uint32_t pil_counter_overhead(void) { return 0u; }
uint32_t pil_counter_nop100(void) { return 0u; }
uint32_t pil_stack_used(void) { return 0u; }

int main(int argc, char** argv)
{
    if (argc != 3) {
        fputs("usage: pil_host IN OUT\n", stderr);
        return 2;
    }
    return pil_replay(argv[1], argv[2]);
}
