#include "rnb_link.h"

#include <string.h>

#include "rnb_map.h"

_Static_assert(RNB_REG_IR_TX_PAYLOAD_COUNT == RNB_IRD_MAX_PAYLOAD &&
                   RNB_REG_IR_RX_PAYLOAD_COUNT == RNB_IRD_MAX_PAYLOAD &&
                   RNB_REG_IR_TX_MAC_COUNT == RNB_IRD_MAC && RNB_REG_IR_RX_MAC_COUNT == RNB_IRD_MAC &&
                   RNB_REG_IR_TX_LEN_MAX == RNB_IRD_MAX_PAYLOAD,
               "the registers hold one frame");
_Static_assert(sizeof(rnb_ir_inbox_t) == RNB_BLOCK_IR_INBOX_SIZE &&
                   sizeof(rnb_ir_outbox_t) == RNB_BLOCK_IR_OUTBOX_SIZE,
               "block structs");

/* Receivers of one robot decode the same frame within the TSOP's spread of delays. */
#define SAME_FRAME_US 5000u
/* After its own data frame a board ignores its receivers this long (TSOP tail, AGC). */
#define GUARD_US RNB_IR_BLANK_GUARD_US

static void inc(uint16_t *c)
{
    if (*c < 0xFFFFu)
        (*c)++;
}

void rnb_link_init(rnb_link_t *l, uint32_t seed, uint32_t now_us)
{
    memset(l, 0, sizeof *l);
    for (uint8_t k = 0; k < RNB_N_RECEIVERS; k++)
        rnb_ird_rx_init(&l->rx[k]);
    rnb_ird_tx_init(&l->tx, seed, now_us);
    l->next_tag = 1;
    l->last_activity_us = now_us;
    l->last_rx_us = now_us - 2u * SAME_FRAME_US;
    l->last_bad_us[0] = l->last_bad_us[1] = now_us - 2u * SAME_FRAME_US;
}

void rnb_link_edge(rnb_link_t *l, uint8_t sector, uint32_t t_us, uint8_t mark)
{
    if (sector >= RNB_N_RECEIVERS)
        return;
    rnb_ird_rx_edge(&l->rx[sector], t_us, mark);
    if (mark) {
        l->last_activity_us = t_us;
        rnb_ird_tx_sense(&l->tx, t_us);
    }
}

static void keep(rnb_link_t *l, uint8_t sector, const rnb_ird_rx_t *rx)
{
    if (l->n_inbox >= RNB_LINK_RX_QUEUE) {
        inc(&l->err_dropped);
        return;
    }
    rnb_link_rx_frame_t *f = &l->inbox[l->n_inbox++];
    f->tag = l->next_tag;
    l->next_tag = (uint8_t)(l->next_tag == 255u ? 1u : l->next_tag + 1u);
    f->sector = sector;
    f->len = rx->len;
    memcpy(f->bytes, rx->buf, rx->len);
    inc(&l->frames_received);
}

/* One bad result per frame, however many receivers heard it. */
static int first_bad(rnb_link_t *l, int kind, uint32_t now_us)
{
    if (now_us - l->last_bad_us[kind] < SAME_FRAME_US)
        return 0;
    l->last_bad_us[kind] = now_us;
    return 1;
}

int rnb_link_poll_rx(rnb_link_t *l, uint8_t sector, uint32_t now_us, uint8_t own_id)
{
    if (sector >= RNB_N_RECEIVERS)
        return -1;
    rnb_ird_rx_t *rx = &l->rx[sector];
    switch (rnb_ird_rx_poll(rx, now_us)) {
    case RNB_IRD_FRAME: {
        uint8_t sender = rx->buf[0], seq = rx->buf[2];
        uint16_t crc = (uint16_t)((rx->buf[rx->len - 2u] << 8) | rx->buf[rx->len - 1u]);
        if (sender == own_id || sender == 0xFFu)
            return -1;
        int dup = now_us - l->last_rx_us < SAME_FRAME_US && sender == l->last_sender &&
                  seq == l->last_seq && crc == l->last_crc;
        if (!dup) {
            l->last_rx_us = now_us;
            l->last_sender = sender;
            l->last_seq = seq;
            l->last_crc = crc;
            keep(l, sector, rx);
        }
        return sender;
    }
    case RNB_IRD_BAD_CRC:
        if (first_bad(l, 0, now_us)) {
            inc(&l->err_crc);
            l->raised_crc = 1;
        }
        return -1;
    case RNB_IRD_BROKEN:
        l->jam_owed = 1;
        if (first_bad(l, 1, now_us)) {
            inc(&l->err_collision);
            l->raised_collided = 1;
        }
        return -1;
    default:
        return -1;
    }
}

static void blank_all(rnb_link_t *l, uint32_t until_us)
{
    for (uint8_t k = 0; k < RNB_N_RECEIVERS; k++)
        rnb_ird_rx_blank(&l->rx[k], until_us);
}

rnb_link_action_t rnb_link_poll_tx(rnb_link_t *l, uint32_t now_us, int busy, int id_on_air, int may_send)
{
    for (uint8_t k = 0; k < RNB_N_RECEIVERS && !busy; k++)
        busy = rnb_ird_rx_busy(&l->rx[k]);
    uint32_t idle_us = busy ? 0u : now_us - l->last_activity_us;
    int may_start = may_send && !id_on_air && !l->id_owed;
    rnb_ird_tx_event_t ev = rnb_ird_tx_poll(&l->tx, now_us, idle_us, may_start);
    switch (ev) {
    case RNB_IRD_TX_START:
        blank_all(l, l->tx.on_air_until_us + GUARD_US);
        return RNB_LINK_START;
    case RNB_IRD_TX_SENT:
        inc(&l->frames_sent);
        l->raised_sent = 1;
        l->id_owed = 1;
        return RNB_LINK_NOTHING;
    case RNB_IRD_TX_GAVE_UP:
    case RNB_IRD_TX_ABORTED:
        if (ev == RNB_IRD_TX_GAVE_UP)
            inc(&l->err_dropped);
        inc(&l->err_collision);
        l->raised_collided = 1;
        l->id_owed = 1;
        blank_all(l, now_us + GUARD_US);
        return RNB_LINK_ABORT;
    default:
        return RNB_LINK_NOTHING;
    }
}

void rnb_link_id_sent(rnb_link_t *l) { l->id_owed = 0; }

int rnb_link_rx_busy(const rnb_link_t *l)
{
    for (uint8_t k = 0; k < RNB_N_RECEIVERS; k++)
        if (rnb_ird_rx_busy(&l->rx[k]))
            return 1;
    return 0;
}

int rnb_link_on_air(const rnb_link_t *l) { return l->tx.state == RNB_IRD_TX_ON_AIR; }

void rnb_link_outbox(rnb_link_t *l, const uint8_t *block, uint8_t own_id)
{
    rnb_ir_outbox_t o;
    memcpy(&o, block, sizeof o);
    if (o.ir_tx_send != 1u || rnb_ird_tx_has_seq(&l->tx, o.ir_tx_seq))
        return;
    rnb_ird_frame_t f;
    f.len = rnb_ird_build(own_id, o.ir_tx_type, o.ir_tx_seq, o.ir_tx_payload, o.ir_tx_len,
                          o.ir_tx_mac, f.bytes);
    if (!rnb_ird_tx_queue(&l->tx, &f))
        inc(&l->err_dropped);
}

void rnb_link_consume(rnb_link_t *l, uint8_t tag)
{
    if (tag == 0u || l->n_inbox == 0u || l->inbox[0].tag != tag)
        return;
    for (uint8_t i = 1; i < l->n_inbox; i++)
        l->inbox[i - 1u] = l->inbox[i];
    l->n_inbox--;
}

void rnb_link_inbox_bytes(const rnb_link_t *l, uint8_t *out)
{
    rnb_ir_inbox_t b;
    memset(&b, 0, sizeof b);
    b.ir_rx_sender = 0xFFu;
    b.ir_rx_sector = 0xFFu;
    if (l->n_inbox) {
        const rnb_link_rx_frame_t *f = &l->inbox[0];
        uint8_t len = f->bytes[3];
        b.ir_rx_tag = f->tag;
        b.ir_rx_sender = f->bytes[0];
        b.ir_rx_type = f->bytes[1];
        b.ir_rx_seq = f->bytes[2];
        b.ir_rx_len = len;
        b.ir_rx_sector = f->sector;
        memcpy(b.ir_rx_payload, f->bytes + RNB_IRD_HEADER, len);
        memcpy(b.ir_rx_mac, f->bytes + RNB_IRD_HEADER + len, RNB_IRD_MAC);
    }
    memcpy(out, &b, RNB_BLOCK_IR_INBOX_SIZE - 2u);
}
