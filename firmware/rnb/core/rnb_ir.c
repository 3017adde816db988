#include "rnb_ir.h"

/* Acceptance windows, in tenths of T: wide enough for TSOP distortion, narrow enough that two
 * merged bursts fall outside them. */
#define T10(x) ((uint32_t)(x) * RNB_IR_T_US / 10u)
#define START_MARK_MIN T10(25)
#define START_MARK_MAX T10(55)
#define START_PERIOD_MIN T10(50)
#define START_PERIOD_MAX T10(70)
#define DATA_MARK_MIN T10(3)
#define DATA_MARK_MAX T10(20)
#define BIT0_PERIOD_MIN T10(15)
#define BIT_THRESHOLD T10(25)
#define BIT1_PERIOD_MAX T10(35)
#define END_GAP_US (RNB_IR_END_GAP_T * RNB_IR_T_US)

static void inc(uint16_t *c)
{
    if (*c < 0xFFFFu)
        (*c)++;
}

uint8_t rnb_ir_crc4(uint8_t id)
{
    /* Bitwise CRC-4, polynomial x^4 + x + 1 (0x3), MSB first, initial value 0. */
    uint8_t crc = 0;
    for (int i = 7; i >= 0; i--) {
        uint8_t in = (uint8_t)((id >> i) & 1u);
        uint8_t top = (uint8_t)((crc >> 3) & 1u);
        crc = (uint8_t)((crc << 1) & 0x0Fu);
        if (in ^ top)
            crc ^= 0x03u;
    }
    return crc;
}

uint8_t rnb_ir_encode(uint8_t id, uint16_t *d)
{
    uint16_t word = (uint16_t)(((uint16_t)id << RNB_IR_CHECK_BITS) | rnb_ir_crc4(id));
    uint8_t n = 0;
    d[n++] = (uint16_t)(RNB_IR_START_MARK_T * RNB_IR_T_US);
    d[n++] = (uint16_t)(RNB_IR_START_SPACE_T * RNB_IR_T_US);
    for (int b = (int)RNB_IR_FRAME_BITS - 1; b >= 0; b--) {
        uint32_t period = ((word >> b) & 1u) ? RNB_IR_BIT1_PERIOD_T : RNB_IR_BIT0_PERIOD_T;
        d[n++] = (uint16_t)RNB_IR_T_US;
        d[n++] = (uint16_t)((period - 1u) * RNB_IR_T_US);
    }
    d[n++] = (uint16_t)RNB_IR_T_US; /* stop mark: closes the last bit's period */
    return n;
}

void rnb_ir_rx_init(rnb_ir_rx_t *rx)
{
    *rx = (rnb_ir_rx_t){0};
    rx->pending_id = -1;
}

static void reject_timing(rnb_ir_rx_t *rx)
{
    inc(&rx->frames_bad_timing);
    rx->state = RNB_IR_IDLE;
}

static void begin_frame(rnb_ir_rx_t *rx, uint32_t t)
{
    rx->state = RNB_IR_IN_START_MARK;
    rx->mark_start_us = t;
    rx->frame_start_us = t;
    rx->bits = 0;
    rx->n_bits = 0;
}

/* The end gap has passed: check the frame and hold its ID for the next poll. */
static void finish_frame(rnb_ir_rx_t *rx)
{
    rx->state = RNB_IR_IDLE;
    uint8_t id = (uint8_t)(rx->bits >> RNB_IR_CHECK_BITS);
    if ((rx->bits & 0x0Fu) != rnb_ir_crc4(id)) {
        inc(&rx->frames_bad_crc);
        return;
    }
    inc(&rx->frames_ok);
    rx->pending_id = id;
}

static void mark_begins(rnb_ir_rx_t *rx, uint32_t t, uint32_t since_last_edge)
{
    uint32_t period = t - rx->mark_start_us;
    switch (rx->state) {
    case RNB_IR_END_GAP:
        if (since_last_edge >= END_GAP_US) {
            /* The gap was complete before this mark: the frame stands, a new one begins. */
            finish_frame(rx);
            begin_frame(rx, t);
            return;
        }
        reject_timing(rx);
        begin_frame(rx, t);
        return;
    case RNB_IR_AFTER_START:
        if (period < START_PERIOD_MIN || period > START_PERIOD_MAX) {
            reject_timing(rx);
            begin_frame(rx, t);
            return;
        }
        rx->state = RNB_IR_IN_DATA_MARK;
        rx->mark_start_us = t;
        return;
    case RNB_IR_IN_DATA_SPACE:
        if (period < BIT0_PERIOD_MIN || period > BIT1_PERIOD_MAX) {
            reject_timing(rx);
            begin_frame(rx, t);
            return;
        }
        rx->bits = (uint16_t)((rx->bits << 1) | (period >= BIT_THRESHOLD ? 1u : 0u));
        rx->n_bits++;
        rx->state = RNB_IR_IN_DATA_MARK;
        rx->mark_start_us = t;
        return;
    case RNB_IR_IDLE:
        begin_frame(rx, t);
        return;
    default:
        /* A mark start inside a mark means a lost edge; a mark inside the end gap is another
         * burst on top of this one's tail. Either way this frame is unusable; the new mark may
         * start a frame of its own. */
        reject_timing(rx);
        begin_frame(rx, t);
        return;
    }
}

static void mark_ends(rnb_ir_rx_t *rx, uint32_t t)
{
    uint32_t width = t - rx->mark_start_us;
    switch (rx->state) {
    case RNB_IR_IN_START_MARK:
        if (width < START_MARK_MIN || width > START_MARK_MAX) {
            reject_timing(rx);
            return;
        }
        rx->state = RNB_IR_AFTER_START;
        return;
    case RNB_IR_IN_DATA_MARK:
        if (width < DATA_MARK_MIN || width > DATA_MARK_MAX) {
            reject_timing(rx);
            return;
        }
        rx->state = rx->n_bits == RNB_IR_FRAME_BITS ? RNB_IR_END_GAP : RNB_IR_IN_DATA_SPACE;
        return;
    case RNB_IR_IDLE:
        return; /* the tail of a mark we were not following */
    default:
        reject_timing(rx);
        return;
    }
}

void rnb_ir_rx_edge(rnb_ir_rx_t *rx, uint32_t t_us, uint8_t mark)
{
    if (rx->blanking) {
        if ((int32_t)(t_us - rx->blank_until_us) < 0)
            return;
        rx->blanking = 0;
    }
    uint32_t since_last_edge = t_us - rx->last_edge_us;
    rx->last_edge_us = t_us;
    if (mark)
        mark_begins(rx, t_us, since_last_edge);
    else
        mark_ends(rx, t_us);
}

int rnb_ir_rx_poll(rnb_ir_rx_t *rx, uint32_t now_us)
{
    uint32_t since_mark = now_us - rx->mark_start_us;
    if (rx->pending_id >= 0) {
        int id = rx->pending_id;
        rx->pending_id = -1;
        return id;
    }
    switch (rx->state) {
    case RNB_IR_IN_START_MARK:
        if (since_mark > START_MARK_MAX)
            reject_timing(rx);
        return -1;
    case RNB_IR_IN_DATA_MARK:
        if (since_mark > DATA_MARK_MAX)
            reject_timing(rx);
        return -1;
    case RNB_IR_AFTER_START:
        if (since_mark > START_PERIOD_MAX)
            reject_timing(rx);
        return -1;
    case RNB_IR_IN_DATA_SPACE:
        if (since_mark > BIT1_PERIOD_MAX)
            reject_timing(rx); /* frame cut short */
        return -1;
    case RNB_IR_END_GAP:
        if (now_us - rx->last_edge_us < END_GAP_US)
            return -1;
        finish_frame(rx);
        {
            int id = rx->pending_id;
            rx->pending_id = -1;
            return id;
        }
    default:
        return -1;
    }
}

void rnb_ir_rx_blank(rnb_ir_rx_t *rx, uint32_t until_us)
{
    /* A frame completed before our burst began is kept (pending_id). */
    rx->state = RNB_IR_IDLE;
    rx->blanking = 1;
    rx->blank_until_us = until_us;
}

int rnb_ir_rx_busy(const rnb_ir_rx_t *rx)
{
    return rx->state != RNB_IR_IDLE;
}

uint8_t rnb_ir_slot(uint8_t id, uint32_t frame)
{
    /* An integer mixer (xor-shift-multiply): every ID gets an unrelated slot sequence. */
    uint32_t x = ((uint32_t)id << 24) ^ frame ^ 0x5bd1e995u;
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return (uint8_t)(x % RNB_IR_N_SLOTS);
}

void rnb_ir_tx_init(rnb_ir_tx_t *tx, uint8_t id, uint32_t now_us)
{
    *tx = (rnb_ir_tx_t){0};
    tx->id = id;
    tx->enabled = 1;
    tx->frame_start_us = now_us;
}

int rnb_ir_tx_poll(rnb_ir_tx_t *tx, uint32_t now_us, int channel_busy)
{
    /* Frame start moves forward with time, so the schedule survives the 32-bit clock wrap. */
    uint32_t elapsed_frames = (now_us - tx->frame_start_us) / RNB_IR_FRAME_US;
    if (elapsed_frames) {
        tx->frame_start_us += elapsed_frames * RNB_IR_FRAME_US;
        tx->frame += elapsed_frames;
        tx->sent_this_frame = 0;
    }
    if (tx->sent_this_frame || !tx->enabled)
        return 0;
    uint32_t into_frame = now_us - tx->frame_start_us;
    uint32_t slot_start = (uint32_t)rnb_ir_slot(tx->id, tx->frame) * RNB_IR_SLOT_US;
    if (into_frame < slot_start)
        return 0;
    tx->sent_this_frame = 1;
    /* Too late in the slot: the burst would spill into the next one. */
    if (into_frame - slot_start > RNB_IR_SLOT_US - RNB_IR_MAX_BURST_US - RNB_IR_END_GAP_T * RNB_IR_T_US)
        return 0;
    if (channel_busy) {
        inc(&tx->bursts_deferred);
        return 0;
    }
    inc(&tx->bursts_sent);
    return 1;
}

uint32_t rnb_ir_tx_quiet_us(const rnb_ir_tx_t *tx, uint32_t now_us)
{
    /* rnb_ir_tx_poll's frame arithmetic, without moving the schedule */
    uint32_t elapsed_frames = (now_us - tx->frame_start_us) / RNB_IR_FRAME_US;
    uint32_t frame_start = tx->frame_start_us + elapsed_frames * RNB_IR_FRAME_US;
    uint32_t frame = tx->frame + elapsed_frames;
    uint32_t into_frame = now_us - frame_start;
    if (elapsed_frames || !tx->sent_this_frame) {
        uint32_t slot_start = (uint32_t)rnb_ir_slot(tx->id, frame) * RNB_IR_SLOT_US;
        return into_frame >= slot_start ? 0u : slot_start - into_frame;
    }
    return RNB_IR_FRAME_US - into_frame + (uint32_t)rnb_ir_slot(tx->id, frame + 1u) * RNB_IR_SLOT_US;
}
