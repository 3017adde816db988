/*
 * IR robot identification: the line code, the per-sector decoder and the emission schedule.
 *
 * Line code (pulse distance, carrier 40 kHz for TSOP38240-class receivers, unit T = RNB_IR_T_US
 * = 300 us = exactly 12 carrier cycles, above those receivers' minimum burst of 10 cycles):
 *
 *   start mark 4T, start space 2T,
 *   13 marks of 1T; the 12 periods between consecutive mark starts carry the bits, MSB first:
 *   period 2T = 0, period 3T = 1. Bits: 8 robot-ID bits, then 4 check bits = CRC-4 of the ID
 *   (polynomial x^4 + x + 1, initial value 0: Hamming distance 3 over 8 data bits, so every 1- and
 *   2-bit error and every burst of up to 4 bits is caught).
 *   The 13th mark is the stop mark; a frame counts only after RNB_IR_END_GAP_T * T of silence.
 *   Length: 31T..43T = 9.3..12.9 ms.
 *
 * Bits are decoded from mark-start to mark-start periods because a TSOP delays both the start
 * and the end of a mark, by different amounts that depend on signal level: mark widths are
 * distorted by +-100 us or more, periods between starts much less.
 *
 * Rejections: a mark or period outside its window, a frame cut short (no mark within the longest
 * period), a new mark before the end gap (another burst overlapping the tail), a CRC mismatch.
 * Two bursts that overlap merge into marks and periods that fall outside the windows or into a
 * CRC error; in the tests no overlap ever decodes to a wrong ID.
 *
 * Emission schedule: time is split into frames of RNB_IR_N_SLOTS slots of RNB_IR_SLOT_US, one
 * burst per frame. The slot of a frame is a hash of (robot ID, frame number): robots' clocks are
 * not synchronised, so a fixed slot per ID would let two robots whose frames happen to align
 * collide frame after frame; hopping makes a collision a one-frame event (probability
 * 1/RNB_IR_N_SLOTS with aligned frames). A robot skips its burst when one of its receivers is in
 * the middle of a frame (carrier sense), and its decoders ignore everything during its own burst
 * plus a guard time, so it neither blinds its own receivers' decoding nor reads its own ID.
 */
#ifndef RNB_IR_H
#define RNB_IR_H

#include <stdint.h>

#define RNB_IR_T_US 300u
#define RNB_IR_START_MARK_T 4u
#define RNB_IR_START_SPACE_T 2u
#define RNB_IR_BIT0_PERIOD_T 2u
#define RNB_IR_BIT1_PERIOD_T 3u
#define RNB_IR_ID_BITS 8u
#define RNB_IR_CHECK_BITS 4u
#define RNB_IR_FRAME_BITS (RNB_IR_ID_BITS + RNB_IR_CHECK_BITS)
#define RNB_IR_END_GAP_T 4u
/* Alternating mark/space durations of one burst: start mark, start space, 13 marks, 12 spaces. */
#define RNB_IR_BURST_DURATIONS (2u + 2u * RNB_IR_FRAME_BITS + 1u)
#define RNB_IR_MAX_BURST_US                                                                    \
    (RNB_IR_T_US * (RNB_IR_START_MARK_T + RNB_IR_START_SPACE_T +                              \
                    RNB_IR_FRAME_BITS * RNB_IR_BIT1_PERIOD_T + 1u))

/* Slot = longest burst + end gap + receiver recovery. */
#define RNB_IR_N_SLOTS 8u
#define RNB_IR_SLOT_US 16000u
#define RNB_IR_FRAME_US (RNB_IR_N_SLOTS * RNB_IR_SLOT_US)
/* After its own burst a robot ignores its receivers this long (TSOP tail, AGC recovery). */
#define RNB_IR_BLANK_GUARD_US 1500u

uint8_t rnb_ir_crc4(uint8_t id);

/*
 * Fills durations[0..RNB_IR_BURST_DURATIONS-1] with the burst carrying id: even entries are
 * marks (carrier on), odd entries spaces, in microseconds. Returns the number of entries.
 */
uint8_t rnb_ir_encode(uint8_t id, uint16_t *durations);

typedef enum {
    RNB_IR_IDLE = 0,
    RNB_IR_IN_START_MARK,
    RNB_IR_AFTER_START,   /* start mark accepted, waiting for the first data mark */
    RNB_IR_IN_DATA_MARK,
    RNB_IR_IN_DATA_SPACE,
    RNB_IR_END_GAP        /* all bits and the stop mark seen, waiting for silence */
} rnb_ir_rx_state_t;

typedef struct {
    uint8_t state;
    uint8_t n_bits;
    uint16_t bits;
    uint32_t mark_start_us;   /* start of the current/last mark */
    uint32_t frame_start_us;
    uint32_t last_edge_us;
    uint32_t blank_until_us;
    uint8_t blanking;
    int16_t pending_id;       /* a frame completed by the edge that followed its end gap */
    /* Counters, saturating at 0xFFFF. */
    uint16_t frames_ok;
    uint16_t frames_bad_timing;
    uint16_t frames_bad_crc;
} rnb_ir_rx_t;

void rnb_ir_rx_init(rnb_ir_rx_t *rx);

/* One receiver edge: mark = 1 when the carrier appears (TSOP output falls), 0 when it goes. */
void rnb_ir_rx_edge(rnb_ir_rx_t *rx, uint32_t t_us, uint8_t mark);

/*
 * Checks time-outs; returns the decoded robot ID (0..255) when a complete, valid frame has been
 * followed by the end gap, -1 otherwise. Call at least every few milliseconds.
 */
int rnb_ir_rx_poll(rnb_ir_rx_t *rx, uint32_t now_us);

/* Ignore every edge until until_us (own emission); a frame in progress is dropped. */
void rnb_ir_rx_blank(rnb_ir_rx_t *rx, uint32_t until_us);

/* 1 while the decoder is inside a frame: the channel is busy. */
int rnb_ir_rx_busy(const rnb_ir_rx_t *rx);

/* Slot (0..RNB_IR_N_SLOTS-1) of robot id in frame number frame. */
uint8_t rnb_ir_slot(uint8_t id, uint32_t frame);

typedef struct {
    uint8_t id;
    uint8_t enabled;
    uint32_t frame_start_us;  /* start of the current frame */
    uint32_t frame;           /* current frame number */
    uint8_t sent_this_frame;
    uint16_t bursts_sent;
    uint16_t bursts_deferred; /* skipped because the channel was busy */
} rnb_ir_tx_t;

void rnb_ir_tx_init(rnb_ir_tx_t *tx, uint8_t id, uint32_t now_us);

/*
 * Returns 1 when the robot should start its burst now: its slot in the current frame has begun,
 * it has not emitted in this frame, emission is enabled and channel_busy is 0. A busy channel at
 * slot start skips this frame's burst. Call every millisecond or more often.
 */
int rnb_ir_tx_poll(rnb_ir_tx_t *tx, uint32_t now_us, int channel_busy);

/* Microseconds from now_us until rnb_ir_tx_poll may next return 1 (0: its slot has begun and
 * the burst of this frame is not sent yet), whatever emission is set to. */
uint32_t rnb_ir_tx_quiet_us(const rnb_ir_tx_t *tx, uint32_t now_us);

#endif /* RNB_IR_H */
