/*
 * hil_link.c: see hil_link.h. Hand-written, not generated.
 *
 * A frame whose CRC fails is counted and dropped by the mavgen framer
 * (mavlink_frame_char_buffer, which then looks for the next start byte); bytes
 * between frames are skipped the same way. A sensor message is kept in its
 * slot with its time stamp; one stamped before the next tick to run is late
 * (dropped), one stamped as the slot already is, a duplicate. On MBD_TICK for
 * tick k the firmware runs every tick it has not run before k without messages
 * (the generated tick then refuses a tick on which a loop is due, and holds the
 * outputs), then k with the slots stamped k (NaN in the fields of the others).
 */
#include "hil_link.h"

#include <string.h>

void hil_link_init(hil_link_t* L)
{
    int i;
    memset(L, 0, sizeof *L);
    for (i = 0; i < HIL_N_SLOTS; ++i) L->slot[i].stamp = UINT64_MAX; /* nothing received */
}

static int clock_message(hil_link_t* L, hil_event_t* ev)
{
    mavlink_mbd_tick_t t;
    uint32_t k;
    mavlink_msg_mbd_tick_decode(&L->msg, &t);
    if (t.flags & HIL_TICK_END) {
        ev->tick = L->next_tick;
        ev->t_us = t.time_usec;
        ev->flags = t.flags;
        return HIL_EV_END;
    }
    if (t.time_usec % HIL_TICK_US != 0u) return HIL_EV_NONE;
    k = (uint32_t)(t.time_usec / HIL_TICK_US);
    if (k < L->next_tick) { /* a repeated or late clock: that tick has run */
        L->duplicates++;
        return HIL_EV_NONE;
    }
    ev->tick = k;
    ev->t_us = t.time_usec;
    ev->flags = t.flags;
    return HIL_EV_TICK;
}

int hil_link_byte(hil_link_t* L, uint8_t c, hil_event_t* ev)
{
    uint64_t stamp;
    float v[HIL_SLOT_WIDTH];
    int i;
    const uint8_t r = mavlink_frame_char_buffer(&L->rx, &L->rx_status, c, &L->msg, &L->msg_status);
    if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
        L->crc_errors++;
        return HIL_EV_NONE;
    }
    if (r != MAVLINK_FRAMING_OK) return HIL_EV_NONE;
    L->frames_ok++;
    if (L->msg.msgid == HIL_MSG_TICK) return clock_message(L, ev);
    i = hil_decode(&L->msg, &stamp, v);
    if (i < 0) return HIL_EV_NONE;
    if (stamp < (uint64_t)L->next_tick * HIL_TICK_US) {
        L->late++;
        return HIL_EV_NONE;
    }
    if (L->slot[i].stamp == stamp) L->duplicates++;
    L->slot[i].stamp = stamp;
    memcpy(L->slot[i].v, v, sizeof v);
    return HIL_EV_NONE;
}

uint8_t hil_link_ran(hil_link_t* L, uint32_t tick, int status, int with_messages)
{
    uint8_t link = 0u;
    L->next_tick = tick + 1u;
    L->ticks++;
    if (status & HIL_INPUT_INVALID) L->refused++;
    if (!with_messages && (status & HIL_INPUT_INVALID)) L->missed++; /* a due tick whose clock was lost */
    if (with_messages && status == 0) {
        L->stale_ticks = 0u;
    } else if (L->stale_ticks < 0xFFFFu) {
        L->stale_ticks++;
    }
    if (status & HIL_INPUT_INVALID) link |= with_messages ? HIL_LINK_STALE : HIL_LINK_MISSED_TICKS;
    if (L->stale_ticks >= HIL_FAILSAFE_TICKS) {
        link |= HIL_LINK_FAILSAFE;
        L->failsafe_ticks++;
    }
    return link;
}
