/*
 * machine/ieeefp.h for compiling newlib's float math (libm/math, libm/common)
 * on the host, x86-64 with glibc headers: little-endian IEEE 754, and the
 * classic fdlibm-derived code (__OBSOLETE_MATH), which is what the
 * arm-none-eabi multilib for a single-precision FPU (thumb/v7e-m+fp/hard)
 * is built from. Used by codegen/firmware/program.py only. Hand-written, not generated.
 */
#ifndef NEWLIB_HOST_IEEEFP_H
#define NEWLIB_HOST_IEEEFP_H
#define __IEEE_LITTLE_ENDIAN
#define __OBSOLETE_MATH_DEFAULT 1
#define __OBSOLETE_MATH 1
#endif
