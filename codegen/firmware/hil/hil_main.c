/*
 * hil_main.c: the HIL firmware for the STM32F405 (QEMU netduinoplus2): the
 * generated float controller behind a MAVLink 2 link on USART1, in lockstep
 * with the host's plant. Hand-written, not generated; the wire format of the
 * controller is hil_map.c (generated from the description).
 *
 * At start, a HEARTBEAT: the host sends nothing before it (QEMU's USART drops
 * bytes that arrive before it is enabled, as a real one would). Per MBD_TICK of tick k: run the controller ticks not run before k without
 * messages, run tick k on the messages stamped k, answer HIL_ACTUATOR_CONTROLS
 * (thrust [N] per motor, or the failsafe thrust), MBD_OUT when asked, and
 * MBD_STATUS with the instructions of the previous answered tick: receiving,
 * framing and decoding its bytes, the controller tick, encoding and sending the
 * answer (TIM2 under -icount shift=0, counter.c), so that every instruction of
 * a tick is in the report. Waiting for a byte is not counted: the core sleeps
 * in WFI, woken by the USART's receive interrupt (pending, masked by PRIMASK:
 * no handler, the byte is read here), which also leaves QEMU's I/O thread the
 * lock it needs to deliver the next byte.
 */
#include <stdint.h>
#include <string.h>

#include "hil_link.h"
#include "pil_io.h"
#include "semihost.h"
#include "usart.h"

#define PCLK2_HZ 84000000u  /* APB2 of a 168 MHz STM32F405 (QEMU ignores it) */
#define BAUD 921600u
#define USART1_CR1 (*(volatile uint32_t*)0x4001100Cu)
#define CR1_RXNEIE (1u << 5)
#define NVIC_ISER1 (*(volatile uint32_t*)0xE000E104u)
#define NVIC_ICPR1 (*(volatile uint32_t*)0xE000E284u)
#define USART1_IRQ_BIT (1u << (37u - 32u)) /* USART1 is IRQ 37 */

static hil_link_t L;
static hil_fc_t fc;
static uint8_t txbuf[4u * MAVLINK_MAX_PACKET_LEN];

static uint8_t rx_wait(void)
{
#ifdef HIL_SPIN
    while (!usart_rx_ready()) {
        unsigned i;
        for (i = 0; i < HIL_SPIN; ++i) __asm__ volatile("nop");
    }
#else
    while (!usart_rx_ready()) {
        NVIC_ICPR1 = USART1_IRQ_BIT;
        if (usart_rx_ready()) break;
        __asm__ volatile("wfi" ::: "memory");
    }
#endif
    return usart_rx();
}

static size_t put(size_t n, const mavlink_message_t* m)
{
    return n + mavlink_msg_to_send_buffer(&txbuf[n], m);
}

typedef struct {
    uint32_t rx, tick, tx, between;
} counts_t;

static void report(const hil_event_t* ev, const counts_t* last, uint32_t overhead)
{
    mavlink_message_t m;
    mavlink_mbd_report_t r;
    memset(&r, 0, sizeof r);
    r.time_usec = ev->t_us;
    r.frames_ok = L.frames_ok;
    r.crc_errors = L.crc_errors;
    r.late = L.late;
    r.duplicates = L.duplicates;
    r.ticks = L.ticks;
    r.refused = L.refused;
    r.missed = L.missed;
    r.failsafe_ticks = L.failsafe_ticks;
    r.instr_rx = last->rx;
    r.instr_tick = last->tick;
    r.instr_tx = last->tx;
    r.instr_between = last->between;
    r.counter_overhead = overhead;
    r.nop100 = pil_counter_nop100();
    r.stack_bytes = pil_stack_used();
    mavlink_msg_mbd_report_encode(1, 1, &m, &r);
    usart_tx(txbuf, put(0u, &m));
}

int main(void)
{
    hil_params_t prm;
    hil_inputs_t in;
    hil_outputs_t out;
    hil_event_t ev;
    counts_t last = {0u, 0u, 0u, 0u}, now;
    uint32_t overhead, rx = 0u;
    int init_status;

    pil_counter_start();
    overhead = pil_counter_overhead();
    hil_fc_default_params(&prm);
    init_status = hil_fc_init(&fc, &prm);
    if (init_status != 0) {
        sh_put_uint("HIL: controller init failed, status ", (unsigned long)init_status);
        return 20;
    }
    hil_link_init(&L);
    usart_init(PCLK2_HZ, BAUD);
    __asm__ volatile("cpsid i" ::: "memory");
    USART1_CR1 |= CR1_RXNEIE;
    NVIC_ISER1 = USART1_IRQ_BIT;
    memset(&out, 0, sizeof out);
    {   /* ready: QEMU's USART drops what arrives before it is enabled, so the host waits for this */
        mavlink_message_t m;
        mavlink_msg_heartbeat_pack(1, 1, &m, MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_GENERIC,
                                   MAV_MODE_FLAG_HIL_ENABLED, 0u, MAV_STATE_STANDBY);
        usart_tx(txbuf, put(0u, &m));
    }

    for (;;) {
        const uint8_t b = rx_wait();
        uint32_t c0 = pil_counter(), c1;
        int e = hil_link_byte(&L, b, &ev);
        c1 = pil_counter();
        rx += c1 - c0 - overhead;
        if (e == HIL_EV_END) {
            report(&ev, &last, overhead);
            sh_puts("HIL: done\n");
            return 0;
        }
        if (e == HIL_EV_TICK) {
            mavlink_message_t m;
            mavlink_mbd_status_t st;
            float motors[HIL_N_MOTORS];
            float controls[16];
            uint8_t link = 0u, n_run = 0u;
            size_t n = 0u;
            int status, i;
            now.between = 0u;
            while (L.next_tick < ev.tick) { /* ticks without messages: no loop due, or their clock was lost */
                uint32_t d;
                c0 = pil_counter();
                status = hil_fc_tick(&fc, NULL, &out);
                c1 = pil_counter();
                d = c1 - c0 - overhead;
                if (d > now.between) now.between = d;
                link |= hil_link_ran(&L, L.next_tick, status, 0);
                n_run++;
            }
            c0 = pil_counter();
            hil_assemble(L.slot, ev.t_us, &in);
            status = hil_fc_tick(&fc, &in, &out);
            c1 = pil_counter();
            now.tick = c1 - c0 - overhead;
            link |= hil_link_ran(&L, ev.tick, status, 1);
            n_run++;
            /* the failsafe is the state after this tick: fresh data ends it */
            link = (uint8_t)((link & ~HIL_LINK_FAILSAFE) |
                             (L.stale_ticks >= HIL_FAILSAFE_TICKS ? HIL_LINK_FAILSAFE : 0u));

            c0 = pil_counter();
            hil_motors(&out, motors);
            memset(controls, 0, sizeof controls);
            for (i = 0; i < HIL_N_MOTORS; ++i)
                controls[i] = (link & HIL_LINK_FAILSAFE) ? HIL_FAILSAFE_THRUST : motors[i];
            mavlink_msg_hil_actuator_controls_pack(1, 1, &m, ev.t_us, controls,
                                                   MAV_MODE_FLAG_HIL_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED,
                                                   HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP);
            n = put(n, &m);
            if (ev.flags & HIL_TICK_SEND_OUT) {
                hil_pack_out(&m, ev.t_us, &out);
                n = put(n, &m);
            }
            st.time_usec = ev.t_us;
            st.instr_rx = last.rx;
            st.instr_tick = last.tick;
            st.instr_tx = last.tx;
            st.instr_between = last.between;
            st.stale_ticks = (uint16_t)L.stale_ticks;
            st.tick_status = (uint8_t)status;
            st.link = link;
            st.ticks_run = n_run;
            mavlink_msg_mbd_status_encode(1, 1, &m, &st);
            n = put(n, &m);
            usart_tx(txbuf, n);
            c1 = pil_counter();
            now.tx = c1 - c0 - overhead;
            now.rx = rx;
            rx = 0u;
            last = now;
        }
    }
}
