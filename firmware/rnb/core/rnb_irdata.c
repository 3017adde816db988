#include "rnb_irdata.h"

#include <string.h>

#include "kobot_crc.h"

/* Acceptance windows in tenths of T, as the ID decoder's (rnb_ir.c): +-0.5 T around each
 * period, marks from 0.3 T to 2 T (a TSOP stretches and shrinks them). */
#define T10(x) ((uint32_t)(x) * RNB_IR_T_US / 10u)
#define START_MARK_MIN T10(25)
#define START_MARK_MAX T10(55)
#define START_PERIOD_MIN T10(50)
#define START_PERIOD_MAX T10(70)
#define MARK_MIN T10(3)
#define MARK_MAX T10(20)
#define PERIOD_MIN T10(25)
#define PERIOD_MAX T10(65)

enum { S_IDLE = 0, S_START_MARK, S_AFTER_START, S_IN_MARK, S_IN_SPACE };

uint8_t rnb_ird_build(uint8_t robot_id, uint8_t type, uint8_t seq, const uint8_t *payload,
                      uint8_t len, const uint8_t mac[RNB_IRD_MAC], uint8_t *out)
{
    if (len > RNB_IRD_MAX_PAYLOAD)
        len = RNB_IRD_MAX_PAYLOAD;
    uint8_t n = 0;
    out[n++] = robot_id;
    out[n++] = type;
    out[n++] = seq;
    out[n++] = len;
    if (len)
        memcpy(out + n, payload, len);
    n = (uint8_t)(n + len);
    memcpy(out + n, mac, RNB_IRD_MAC);
    n = (uint8_t)(n + RNB_IRD_MAC);
    uint16_t crc = kobot_crc16(out, n, KOBOT_CRC16_INIT);
    out[n++] = (uint8_t)(crc >> 8);
    out[n++] = (uint8_t)crc;
    return n;
}

uint8_t rnb_ird_units(const uint8_t *frame, uint8_t n, uint16_t i)
{
    uint32_t last = RNB_IRD_ENTRIES(n) - 1u;
    if (i > last)
        return 0;
    if (i == 0)
        return RNB_IR_START_MARK_T;
    if (i == 1)
        return RNB_IR_START_SPACE_T;
    if ((i & 1u) == 0)
        return 1; /* a symbol's mark, or the stop mark */
    uint16_t sym = (uint16_t)((i - 3u) / 2u);
    uint8_t byte = frame[sym / RNB_IRD_SYMBOLS_PER_BYTE];
    uint8_t shift = (uint8_t)(6u - 2u * (sym % RNB_IRD_SYMBOLS_PER_BYTE));
    uint8_t d = (uint8_t)((byte >> shift) & 3u);
    return (uint8_t)(RNB_IRD_MIN_PERIOD_T - 1u + d);
}

uint32_t rnb_ird_airtime_us(const uint8_t *frame, uint8_t n)
{
    uint32_t units = 0;
    for (uint16_t i = 0; i < RNB_IRD_ENTRIES(n); i++)
        units += rnb_ird_units(frame, n, i);
    return units * RNB_IR_T_US;
}

/* ---------------------------------------------------------------- decoder */

void rnb_ird_rx_init(rnb_ird_rx_t *rx)
{
    memset(rx, 0, sizeof *rx);
}

static void begin(rnb_ird_rx_t *rx, uint32_t t)
{
    rx->state = S_START_MARK;
    rx->mark_start_us = t;
}

/* A mark or period outside the code: after the header it is a broken frame. */
static void violation(rnb_ird_rx_t *rx)
{
    if (rx->n_bytes >= RNB_IRD_HEADER)
        rx->result = RNB_IRD_BROKEN;
    rx->state = S_IDLE;
}

static void finish(rnb_ird_rx_t *rx)
{
    uint8_t n = rx->n_bytes;
    uint16_t crc = kobot_crc16(rx->buf, (size_t)(n - RNB_IRD_CRC), KOBOT_CRC16_INIT);
    int ok = rx->buf[n - 2u] == (uint8_t)(crc >> 8) && rx->buf[n - 1u] == (uint8_t)crc;
    rx->result = ok ? RNB_IRD_FRAME : RNB_IRD_BAD_CRC;
    rx->len = n;
    rx->state = S_IDLE;
}

static void symbol(rnb_ird_rx_t *rx, uint32_t t, uint32_t period)
{
    uint32_t d = (period + RNB_IR_T_US / 2u) / RNB_IR_T_US - RNB_IRD_MIN_PERIOD_T;
    uint8_t *b = &rx->buf[rx->n_bytes];
    *b = (uint8_t)((*b << 2) | (d & 3u));
    if (++rx->n_sym < RNB_IRD_SYMBOLS_PER_BYTE) {
        rx->state = S_IN_MARK;
        rx->mark_start_us = t;
        return;
    }
    rx->n_sym = 0;
    rx->n_bytes++;
    if (rx->n_bytes == RNB_IRD_HEADER) {
        uint8_t len = rx->buf[RNB_IRD_HEADER - 1u];
        if (len > RNB_IRD_MAX_PAYLOAD) {
            /* A length no sender writes: a bit error in the header. */
            rx->result = RNB_IRD_BAD_CRC;
            rx->state = S_IDLE;
            return;
        }
        rx->expect = (uint8_t)(len + RNB_IRD_OVERHEAD);
    }
    if (rx->expect && rx->n_bytes == rx->expect) {
        finish(rx); /* this mark was the stop mark */
        return;
    }
    rx->buf[rx->n_bytes] = 0;
    rx->state = S_IN_MARK;
    rx->mark_start_us = t;
}

static void mark_begins(rnb_ird_rx_t *rx, uint32_t t)
{
    uint32_t period = t - rx->mark_start_us;
    switch (rx->state) {
    case S_AFTER_START:
        if (period < START_PERIOD_MIN || period > START_PERIOD_MAX) {
            begin(rx, t);
            return;
        }
        rx->n_bytes = 0;
        rx->n_sym = 0;
        rx->expect = 0;
        rx->buf[0] = 0;
        rx->state = S_IN_MARK;
        rx->mark_start_us = t;
        return;
    case S_IN_SPACE:
        if (period < PERIOD_MIN || period > PERIOD_MAX) {
            violation(rx);
            begin(rx, t);
            return;
        }
        symbol(rx, t, period);
        return;
    case S_IN_MARK:
        violation(rx); /* a lost edge */
        begin(rx, t);
        return;
    default:
        begin(rx, t);
        return;
    }
}

static void mark_ends(rnb_ird_rx_t *rx, uint32_t t)
{
    uint32_t width = t - rx->mark_start_us;
    switch (rx->state) {
    case S_START_MARK:
        rx->state = (width < START_MARK_MIN || width > START_MARK_MAX) ? S_IDLE : S_AFTER_START;
        return;
    case S_IN_MARK:
        if (width < MARK_MIN || width > MARK_MAX) {
            violation(rx);
            return;
        }
        rx->state = S_IN_SPACE;
        return;
    case S_IDLE:
        return;
    default:
        violation(rx);
        return;
    }
}

void rnb_ird_rx_edge(rnb_ird_rx_t *rx, uint32_t t_us, uint8_t mark)
{
    if (rx->blanking) {
        if ((int32_t)(t_us - rx->blank_until_us) < 0)
            return;
        rx->blanking = 0;
    }
    if (mark)
        mark_begins(rx, t_us);
    else
        mark_ends(rx, t_us);
}

rnb_ird_result_t rnb_ird_rx_poll(rnb_ird_rx_t *rx, uint32_t now_us)
{
    uint32_t since = now_us - rx->mark_start_us;
    switch (rx->state) {
    case S_START_MARK:
        if (since > START_MARK_MAX)
            rx->state = S_IDLE;
        break;
    case S_AFTER_START:
        if (since > START_PERIOD_MAX)
            rx->state = S_IDLE;
        break;
    case S_IN_MARK:
        if (since > MARK_MAX)
            violation(rx); /* carrier too long: two senders at once */
        break;
    case S_IN_SPACE:
        if (since > PERIOD_MAX)
            violation(rx); /* cut short */
        break;
    default:
        break;
    }
    rnb_ird_result_t r = (rnb_ird_result_t)rx->result;
    rx->result = RNB_IRD_NONE;
    return r;
}

void rnb_ird_rx_blank(rnb_ird_rx_t *rx, uint32_t until_us)
{
    rx->state = S_IDLE;
    rx->blanking = 1;
    rx->blank_until_us = until_us;
}

int rnb_ird_rx_busy(const rnb_ird_rx_t *rx)
{
    return rx->state != S_IDLE;
}

/* ---------------------------------------------------------------- sender */

static uint32_t next_rand(rnb_ird_tx_t *tx)
{
    uint32_t x = tx->rng ? tx->rng : 0x9E3779B9u;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    tx->rng = x;
    return x;
}

static uint32_t draw_backoff_us(rnb_ird_tx_t *tx)
{
    return (next_rand(tx) % tx->cw) * RNB_IRD_SLOT_US;
}

void rnb_ird_tx_init(rnb_ird_tx_t *tx, uint32_t seed, uint32_t now_us)
{
    memset(tx, 0, sizeof *tx);
    tx->cw = RNB_IRD_CW_MIN;
    tx->rng = seed ? seed : 1u;
    tx->last_poll_us = now_us;
}

int rnb_ird_tx_queue(rnb_ird_tx_t *tx, const rnb_ird_frame_t *f)
{
    if (tx->n_queued >= RNB_IRD_TX_QUEUE || f->len < RNB_IRD_OVERHEAD || f->len > RNB_IRD_MAX_FRAME)
        return 0;
    tx->queue[tx->n_queued++] = *f;
    return 1;
}

int rnb_ird_tx_has_seq(const rnb_ird_tx_t *tx, uint8_t seq)
{
    for (uint8_t i = 0; i < tx->n_queued; i++)
        if (tx->queue[i].bytes[2] == seq)
            return 1;
    return 0;
}

static void pop(rnb_ird_tx_t *tx)
{
    for (uint8_t i = 1; i < tx->n_queued; i++)
        tx->queue[i - 1u] = tx->queue[i];
    tx->n_queued--;
    tx->attempts = 0;
    tx->state = RNB_IRD_TX_IDLE;
}

static rnb_ird_tx_event_t on_air(rnb_ird_tx_t *tx, uint32_t now_us)
{
    if (tx->collided) {
        tx->on_air_until_us = now_us; /* the carrier stops now */
        if (tx->attempts >= RNB_IRD_MAX_ATTEMPTS) {
            pop(tx);
            tx->cw = RNB_IRD_CW_MIN;
            return RNB_IRD_TX_GAVE_UP;
        }
        tx->cw = (uint8_t)(tx->cw * 2u > RNB_IRD_CW_MAX ? RNB_IRD_CW_MAX : tx->cw * 2u);
        tx->backoff_us = draw_backoff_us(tx);
        tx->state = RNB_IRD_TX_WAIT;
        return RNB_IRD_TX_ABORTED;
    }
    if ((int32_t)(now_us - tx->on_air_until_us) < 0)
        return RNB_IRD_TX_NOTHING;
    pop(tx);
    tx->cw = RNB_IRD_CW_MIN;
    return RNB_IRD_TX_SENT;
}

rnb_ird_tx_event_t rnb_ird_tx_poll(rnb_ird_tx_t *tx, uint32_t now_us, uint32_t idle_us, int may_start)
{
    uint32_t dt = now_us - tx->last_poll_us;
    tx->last_poll_us = now_us;
    if (tx->state == RNB_IRD_TX_ON_AIR)
        return on_air(tx, now_us);
    if (tx->n_queued == 0)
        return RNB_IRD_TX_NOTHING;
    if (tx->state == RNB_IRD_TX_IDLE) {
        tx->state = RNB_IRD_TX_WAIT;
        /* An idle channel takes a first attempt at once; a busy one sends it to back-off. */
        tx->backoff_us = idle_us >= RNB_IRD_LBT_IDLE_US ? 0u : draw_backoff_us(tx);
        return RNB_IRD_TX_NOTHING;
    }
    if (idle_us < RNB_IRD_LBT_IDLE_US)
        return RNB_IRD_TX_NOTHING; /* back-off frozen while the channel is busy */
    uint32_t idle_beyond = idle_us - RNB_IRD_LBT_IDLE_US;
    uint32_t counted = dt < idle_beyond ? dt : idle_beyond;
    tx->backoff_us = tx->backoff_us > counted ? tx->backoff_us - counted : 0u;
    if (tx->backoff_us || !may_start)
        return RNB_IRD_TX_NOTHING;
    const rnb_ird_frame_t *f = &tx->queue[0];
    tx->state = RNB_IRD_TX_ON_AIR;
    tx->attempts++;
    tx->collided = 0;
    tx->on_air_since_us = now_us;
    tx->on_air_until_us = now_us + rnb_ird_airtime_us(f->bytes, f->len);
    tx->cursor = 0;
    tx->cursor_us = now_us;
    return RNB_IRD_TX_START;
}

void rnb_ird_tx_sense(rnb_ird_tx_t *tx, uint32_t t_us)
{
    if (tx->state != RNB_IRD_TX_ON_AIR || tx->collided)
        return;
    if ((int32_t)(t_us - tx->on_air_since_us) < 0 || (int32_t)(t_us - tx->on_air_until_us) >= 0)
        return;
    const rnb_ird_frame_t *f = &tx->queue[0];
    uint16_t n_entries = (uint16_t)RNB_IRD_ENTRIES(f->len);
    /* Walk the own line code to the entry in progress at t; edges of different receivers may
     * come a little out of order, and then the walk starts again from the frame's start. */
    if ((int32_t)(t_us - tx->cursor_us) < 0) {
        tx->cursor = 0;
        tx->cursor_us = tx->on_air_since_us;
    }
    for (;;) {
        uint32_t next = tx->cursor_us + rnb_ird_units(f->bytes, f->len, tx->cursor) * RNB_IR_T_US;
        if (tx->cursor + 1u >= n_entries || (int32_t)(t_us - next) < 0)
            break;
        tx->cursor++;
        tx->cursor_us = next;
    }
    uint32_t mark_start = tx->cursor_us; /* inside an own mark */
    if (tx->cursor & 1u) /* inside an own space: the mark before it */
        mark_start -= rnb_ird_units(f->bytes, f->len, (uint16_t)(tx->cursor - 1u)) * RNB_IR_T_US;
    if (t_us - mark_start > RNB_IRD_OWN_MARK_WINDOW_US)
        tx->collided = 1;
}
