/*
 * hil_link.h: the firmware's side of the HIL link, without hardware: MAVLink 2
 * framing and CRC (the mavgen headers), the sensor messages into their slots,
 * the lockstep clock (MBD_TICK), the counts of what arrived and the failsafe.
 * The same file runs on the target (hil_main.c) and on the host (hil_shadow.c),
 * where the host learns from it whether a tick's messages reached the
 * firmware's tick. Hand-written, not generated.
 */
#ifndef HIL_LINK_H
#define HIL_LINK_H

#include <stdint.h>

#include "hil_map.h"

enum { HIL_EV_NONE = 0, HIL_EV_TICK = 1, HIL_EV_END = 2 };

typedef struct {
    uint32_t tick;   /* controller tick to run (t_us / HIL_TICK_US) */
    uint64_t t_us;
    uint8_t flags;   /* MBD_TICK.flags */
} hil_event_t;

typedef struct {
    mavlink_message_t rx, msg;
    mavlink_status_t rx_status, msg_status;
    hil_slot_t slot[HIL_N_SLOTS];
    uint32_t next_tick;        /* the next controller tick to run */
    uint32_t stale_ticks;      /* ticks since the controller last ran on fresh data */
    /* counts of the whole flight */
    uint32_t frames_ok, crc_errors, late, duplicates, ticks, refused, missed, failsafe_ticks;
} hil_link_t;

void hil_link_init(hil_link_t* L);
/* one received byte; HIL_EV_TICK / HIL_EV_END when it completes the clock message of a tick to run */
int hil_link_byte(hil_link_t* L, uint8_t c, hil_event_t* ev);
/* after each controller tick: its status, whether it was given the tick's messages (0: a tick run
 * without them, before the one the clock named); the link bits of MBD_STATUS */
uint8_t hil_link_ran(hil_link_t* L, uint32_t tick, int status, int with_messages);

#endif /* HIL_LINK_H */
