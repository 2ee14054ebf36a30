/*
 * nl_host.h: force-included when newlib's float math is compiled on the host.
 * glibc's <math.h> no longer declares the SVID/fdlibm error-handling mode
 * that newlib's wrappers (wf_*.c) test; these are newlib's own definitions
 * (newlib/libc/include/math.h). With s_lib_ver.c compiled as newlib builds it
 * (no _POSIX_MODE), _LIB_VERSION is _IEEE_, as in the arm-none-eabi libm.a
 * (its __fdlib_version byte is 0xff = -1 = __fdlibm_ieee).
 * Used by codegen/firmware/program.py only. Hand-written, not generated.
 */
#ifndef NEWLIB_HOST_NL_HOST_H
#define NEWLIB_HOST_NL_HOST_H
enum __fdlibm_version { __fdlibm_ieee = -1, __fdlibm_posix };
#define _LIB_VERSION_TYPE enum __fdlibm_version
#define _LIB_VERSION __fdlib_version
extern _LIB_VERSION_TYPE _LIB_VERSION;
#define _IEEE_ __fdlibm_ieee
#define _POSIX_ __fdlibm_posix
#endif
