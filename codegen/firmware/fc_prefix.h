/*
 * fc_prefix.h: the generated flight controller named by -DFC=<prefix> (tde_f32, pid_f32, tde, pid ...),
 * its header included and its types under short names, for the hand-written programs that drive any
 * controller (pil_main.c; tests/c/fc_robustness.c). Hand-written, not generated.
 *
 * F(name) is <prefix>_name: F(tick)(...) calls <prefix>_tick.
 */
#ifndef FC_PREFIX_H
#define FC_PREFIX_H

#define STR_(x) #x
#define STR(x) STR_(x)
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(name) CAT(FC, CAT(_, name))
#include STR(FC.h)

typedef F(real) real_t;
typedef F(inputs_t) inputs_t;
typedef F(outputs_t) outputs_t;
typedef F(params_t) params_t;
typedef F(t) fc_t;

#endif
