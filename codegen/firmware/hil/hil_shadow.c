/*
 * hil_shadow.c: the firmware's link logic (hil_link.c, hil_map.c) on the host.
 * Fed the bytes the host sends, in the same order, it tells which controller
 * ticks the firmware will run on them and with which inputs: the host waits
 * for exactly those answers (lockstep without wall-clock timeouts, the same
 * whatever the machine's load), and the test replays those inputs on the host
 * build of the controller. Hand-written, not generated.
 */
#include <math.h>
#include <string.h>

#include "hil_link.h"

#define EXPORT __attribute__((visibility("default")))

static hil_link_t L;

EXPORT void shadow_init(void);
EXPORT int shadow_feed(const uint8_t* bytes, int n, uint32_t* ticks, uint8_t* kinds, float* inputs, int max);
EXPORT void shadow_counts(uint32_t* c);
EXPORT int shadow_n_inputs(void);

void shadow_init(void)
{
    hil_link_init(&L);
}

int shadow_n_inputs(void)
{
    return (int)(sizeof(hil_inputs_t) / sizeof(float));
}

/* Every event the bytes complete (at most max): the tick, its kind (HIL_EV_TICK or HIL_EV_END) and the
 * inputs the firmware assembles for it. Returns the number of events, or -1 if there were more. */
int shadow_feed(const uint8_t* bytes, int n, uint32_t* ticks, uint8_t* kinds, float* inputs, int max)
{
    int i, k = 0;
    for (i = 0; i < n; ++i) {
        hil_event_t ev;
        const int e = hil_link_byte(&L, bytes[i], &ev);
        if (e == HIL_EV_NONE) continue;
        if (k >= max) return -1;
        ticks[k] = ev.tick;
        kinds[k] = (uint8_t)e;
        if (e == HIL_EV_TICK) {
            hil_inputs_t in;
            hil_assemble(L.slot, ev.t_us, &in);
            memcpy(&inputs[(size_t)k * (sizeof in / sizeof(float))], &in, sizeof in);
            L.next_tick = ev.tick + 1u;   /* as hil_link_ran after the firmware ran it */
        }
        k++;
    }
    return k;
}

void shadow_counts(uint32_t* c)
{
    c[0] = L.frames_ok;
    c[1] = L.crc_errors;
    c[2] = L.late;
    c[3] = L.duplicates;
}
