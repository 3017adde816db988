/*
 * The IR data link on the board's registers (protocol/rnb.toml: ir_outbox, ir_inbox,
 * ir_rx_consume, the ir_* status bits and counters): rnb_irdata's decoders and sender between
 * the register file and the receivers/emitter, interleaved with the ID bursts.
 *
 * Interleaving: a data frame starts only while no ID burst is on air, and after each data frame
 * (sent, aborted or given up) the board sends its next ID burst before another data frame, so a
 * robot that exchanges tables stays visible; receivers also take the sender's ID and sector from
 * every data frame they decode. While a data frame is on air the ID schedule sees the channel
 * busy and skips its slot. With emission disabled (emitter_enable 0) no data frame starts either:
 * queued frames wait.
 */
#ifndef RNB_LINK_H
#define RNB_LINK_H

#include <stdint.h>

#include "kobot_map_types.h"
#include "rnb_irdata.h"

#define RNB_LINK_RX_QUEUE 4u
#define RNB_N_RECEIVERS 8u

typedef struct {
    uint8_t tag;
    uint8_t sector;
    uint8_t len;
    uint8_t bytes[RNB_IRD_MAX_FRAME];
} rnb_link_rx_frame_t;

typedef struct {
    rnb_ird_rx_t rx[RNB_N_RECEIVERS];
    rnb_ird_tx_t tx;
    rnb_link_rx_frame_t inbox[RNB_LINK_RX_QUEUE];
    uint8_t n_inbox;
    uint8_t next_tag;
    uint8_t id_owed;          /* an ID burst must go out before the next data frame */
    uint8_t jam_owed;         /* a frame broke here mid-way: answer with a burst now, which its
                               * sender, still on air, senses as a collision and retries */
    uint8_t last_sender, last_seq;
    uint16_t last_crc;
    uint32_t last_rx_us;      /* dedupe: one frame decoded by several receivers */
    uint32_t last_bad_us[2];  /* dedupe of bad-CRC and broken results */
    uint32_t last_activity_us;
    uint16_t err_crc, err_collision, err_dropped;
    uint16_t frames_sent, frames_received;
    /* flags raised since the last publish (sticky status bits) */
    uint8_t raised_sent, raised_crc, raised_collided;
} rnb_link_t;

typedef enum {
    RNB_LINK_NOTHING = 0,
    RNB_LINK_START,   /* start emitting tx.queue[0] (rnb_ird_units) now */
    RNB_LINK_ABORT    /* stop emitting the data frame now */
} rnb_link_action_t;

void rnb_link_init(rnb_link_t *l, uint32_t seed, uint32_t now_us);
/* Every receiver edge, in time order. */
void rnb_link_edge(rnb_link_t *l, uint8_t sector, uint32_t t_us, uint8_t mark);
/* A frame decoded by a receiver: the caller hears its sender in that sector. Returns the
 * sender's ID, or -1. own_id: frames with it are not ours to keep. */
int rnb_link_poll_rx(rnb_link_t *l, uint8_t sector, uint32_t now_us, uint8_t own_id);
/* The sender's step; busy: an ID decoder is inside a burst; id_on_air: own ID burst playing;
 * may_send: emission enabled. */
rnb_link_action_t rnb_link_poll_tx(rnb_link_t *l, uint32_t now_us, int busy, int id_on_air, int may_send);
/* The ID schedule sent a burst: the debt is paid. */
void rnb_link_id_sent(rnb_link_t *l);
/* 1 while a receiver's data decoder is inside a frame. */
int rnb_link_rx_busy(const rnb_link_t *l);
/* 1 while a data frame is on air. */
int rnb_link_on_air(const rnb_link_t *l);
/* Outbox write (block bytes as applied) and inbox consumption (the command's ir_rx_consume). */
void rnb_link_outbox(rnb_link_t *l, const uint8_t *block, uint8_t own_id);
void rnb_link_consume(rnb_link_t *l, uint8_t tag);
/* The inbox block's bytes without its check (RNB_BLOCK_IR_INBOX_SIZE - 2). */
void rnb_link_inbox_bytes(const rnb_link_t *l, uint8_t *out);

#endif /* RNB_LINK_H */
