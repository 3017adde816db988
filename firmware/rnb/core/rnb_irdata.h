/*
 * The IR data link (docs/design/ir-link.md): data frames on the ID bursts' line code, a decoder
 * per receiver, and the sender's medium access.
 *
 * Line code: unit T = RNB_IR_T_US, start mark 4 T, start space 2 T (as the ID bursts), then one
 * 1 T mark per symbol; the period from one mark start to the next carries a dibit d as (3 + d) T,
 * MSB first; a 1 T stop mark closes the last period. An ID burst's 2 T periods are no data
 * symbol and a data frame is at least 40 symbols (an ID burst has 12 periods), so both decoders
 * can listen to the same receiver.
 *
 * Frame bytes: robot_id, type, seq, len (0..RNB_IRD_MAX_PAYLOAD), payload, MAC (4, the sender's
 * Pi computes it; the board carries it), CRC-16 of everything before it (kobot_crc16, init
 * 0xFFFF, big-endian): kobot.controller.irlink.encode_frame gives the same bytes.
 *
 * Medium access: a frame starts only after every receiver has been quiet for RNB_IRD_LBT_IDLE_US
 * (listen before talk; longer than the longest silence inside a frame, the 5 T space of a dibit
 * 3), plus, when the channel was busy or the last attempt collided, a back-off of [0, cw) slots of
 * RNB_IRD_SLOT_US drawn from the board's seeded generator and counted down only while the
 * channel is idle. cw starts at RNB_IRD_CW_MIN and doubles (up to RNB_IRD_CW_MAX) after each
 * collision. While its own frame is on air the board cannot decode (its receivers see its own
 * carrier), but a mark that starts in one of its own spaces, away from its own marks, is another
 * sender: the frame is aborted (collision), retried after back-off, and dropped after
 * RNB_IRD_MAX_ATTEMPTS attempts.
 */
#ifndef RNB_IRDATA_H
#define RNB_IRDATA_H

#include <stdint.h>

#include "rnb_ir.h"

#define RNB_IRD_MAX_PAYLOAD 48u
#define RNB_IRD_HEADER 4u
#define RNB_IRD_MAC 4u
#define RNB_IRD_CRC 2u
#define RNB_IRD_OVERHEAD (RNB_IRD_HEADER + RNB_IRD_MAC + RNB_IRD_CRC)
#define RNB_IRD_MAX_FRAME (RNB_IRD_MAX_PAYLOAD + RNB_IRD_OVERHEAD)
#define RNB_IRD_MIN_PERIOD_T 3u
#define RNB_IRD_SYMBOLS_PER_BYTE 4u
#define RNB_IRD_LBT_IDLE_T 8u
#define RNB_IRD_LBT_IDLE_US (RNB_IRD_LBT_IDLE_T * RNB_IR_T_US)
#define RNB_IRD_SLOT_US RNB_IRD_LBT_IDLE_US
#define RNB_IRD_CW_MIN 8u
#define RNB_IRD_CW_MAX 64u
#define RNB_IRD_MAX_ATTEMPTS 5u
#define RNB_IRD_TX_QUEUE 2u
/* A receiver mark that starts this soon after one of the board's own mark starts is its own
 * carrier (the receiver's turn-on delay, TSOP: 7..15 carrier cycles); any other is a collision. */
#define RNB_IRD_OWN_MARK_WINDOW_US (RNB_IR_T_US + RNB_IR_T_US / 2u)

/* Line-code entries of a frame of n bytes: start mark, start space, a mark and a space per
 * symbol, the stop mark. */
#define RNB_IRD_ENTRIES(n) (2u + 2u * RNB_IRD_SYMBOLS_PER_BYTE * (uint32_t)(n) + 1u)

/* Writes the frame (header, payload, mac, CRC) into out; returns its length in bytes. */
uint8_t rnb_ird_build(uint8_t robot_id, uint8_t type, uint8_t seq, const uint8_t *payload,
                      uint8_t len, const uint8_t mac[RNB_IRD_MAC], uint8_t *out);

/* Duration in units of T of line-code entry i of the frame (even entries marks); 0 past the end. */
uint8_t rnb_ird_units(const uint8_t *frame, uint8_t n, uint16_t i);

/* Whole on-air time of the frame (preamble to the end of the stop mark), in microseconds. */
uint32_t rnb_ird_airtime_us(const uint8_t *frame, uint8_t n);

/* ---- the decoder: one per receiver */
typedef enum {
    RNB_IRD_NONE = 0,
    RNB_IRD_FRAME,     /* a frame with a good CRC is in rx->buf[0..rx->len) */
    RNB_IRD_BAD_CRC,   /* a frame heard whole whose CRC did not match */
    RNB_IRD_BROKEN     /* a frame broken after its header: another sender, or a lost mark */
} rnb_ird_result_t;

typedef struct {
    uint8_t state;
    uint8_t n_bytes;      /* complete bytes in buf */
    uint8_t n_sym;        /* symbols of the byte in progress */
    uint8_t expect;       /* frame length once the header is in, else 0 */
    uint8_t result;       /* rnb_ird_result_t waiting for the next poll */
    uint8_t len;          /* length of the frame in buf when result is RNB_IRD_FRAME */
    uint8_t blanking;
    uint32_t mark_start_us;
    uint32_t blank_until_us;
    uint8_t buf[RNB_IRD_MAX_FRAME];
} rnb_ird_rx_t;

void rnb_ird_rx_init(rnb_ird_rx_t *rx);
void rnb_ird_rx_edge(rnb_ird_rx_t *rx, uint32_t t_us, uint8_t mark);
/* Time-outs, then the result of a frame that ended (once). */
rnb_ird_result_t rnb_ird_rx_poll(rnb_ird_rx_t *rx, uint32_t now_us);
void rnb_ird_rx_blank(rnb_ird_rx_t *rx, uint32_t until_us);
int rnb_ird_rx_busy(const rnb_ird_rx_t *rx);

/* ---- the sender */
typedef struct {
    uint8_t len;
    uint8_t bytes[RNB_IRD_MAX_FRAME];
} rnb_ird_frame_t;

typedef enum { RNB_IRD_TX_IDLE = 0, RNB_IRD_TX_WAIT, RNB_IRD_TX_ON_AIR } rnb_ird_tx_state_t;

typedef struct {
    rnb_ird_frame_t queue[RNB_IRD_TX_QUEUE];
    uint8_t n_queued;
    uint8_t state;
    uint8_t attempts;     /* of the frame at the head of the queue */
    uint8_t cw;
    uint8_t collided;     /* the frame on air met another carrier: abort it */
    uint32_t backoff_us;  /* left to count down while the channel is idle */
    uint32_t last_poll_us;
    uint32_t on_air_since_us;
    uint32_t on_air_until_us;
    uint16_t cursor;      /* own-mark tracking for collision sense: entry and its start */
    uint32_t cursor_us;
    uint32_t rng;
} rnb_ird_tx_t;

typedef enum {
    RNB_IRD_TX_NOTHING = 0,
    RNB_IRD_TX_START,     /* start emitting queue[0] now */
    RNB_IRD_TX_SENT,      /* queue[0] went on air whole and left the queue */
    RNB_IRD_TX_ABORTED,   /* queue[0] collided: stop emitting; it waits for a retry */
    RNB_IRD_TX_GAVE_UP    /* queue[0] collided on its last attempt and left the queue */
} rnb_ird_tx_event_t;

void rnb_ird_tx_init(rnb_ird_tx_t *tx, uint32_t seed, uint32_t now_us);
/* Queues a frame; 0 when the queue is full (the frame is dropped). */
int rnb_ird_tx_queue(rnb_ird_tx_t *tx, const rnb_ird_frame_t *f);
/* 1 while a frame with this sequence number is queued (a repeated outbox write). */
int rnb_ird_tx_has_seq(const rnb_ird_tx_t *tx, uint8_t seq);
/* idle_us: how long every receiver has been quiet; may_start: 0 while the board owes an ID
 * burst or emits one. Call at least every millisecond. */
rnb_ird_tx_event_t rnb_ird_tx_poll(rnb_ird_tx_t *tx, uint32_t now_us, uint32_t idle_us, int may_start);
/* A receiver mark began at t_us while the frame is on air: a collision unless it is the
 * board's own carrier. */
void rnb_ird_tx_sense(rnb_ird_tx_t *tx, uint32_t t_us);

#endif /* RNB_IRDATA_H */
