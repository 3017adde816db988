/*
 * IR receivers and emitters, and the microsecond clock they share.
 *
 * Clock: TIM2 counts at 1 MHz (16 bit); its overflow interrupt extends it to 32 bits. TIM3 is
 * started by TIM2's enable (trigger mode) with the same prescaler, so both counters hold the same
 * value and TIM3's captures use TIM2's extension.
 *
 * Receivers: the eight capture channels of TIM2/TIM3 take the TSOP outputs. A channel captures
 * one polarity at a time; its interrupt flips the polarity and queues (time, sector, mark) for the
 * main loop, which feeds the decoders in order. The pin level read after the flip re-synchronises
 * a channel that lost an edge (the decoder then rejects the broken frame).
 *
 * Emitters: TIM1 CH1 makes the 40 kHz carrier (PWM, 50 %). The repetition counter fires the
 * update interrupt every 12 carrier periods = one line-code unit T = 300 us; the interrupt walks
 * the burst's mark/space durations, switching the output between PWM and forced-inactive.
 */
#ifndef RNB_IR_IO_H
#define RNB_IR_IO_H

#include <stdint.h>

void ir_io_init(uint32_t apb1_timer_hz, uint32_t apb2_timer_hz);

uint32_t ir_io_now_us(void);

typedef struct {
    uint32_t t_us;
    uint8_t sector;
    uint8_t mark;
} ir_edge_t;

/* Next queued receiver edge: 1 and *e filled, or 0 when the queue is empty. */
int ir_io_next_edge(ir_edge_t *e);
/* 1 while edges wait in the queue (for a main loop that sleeps: check with interrupts off). */
int ir_io_edges_queued(void);
/* Edges lost because the main loop fell behind (queue full). */
uint32_t ir_io_lost_edges(void);

/* Plays one burst (durations in us, multiples of RNB_IR_T_US, marks first); ignored while the
 * previous one is still playing. */
void ir_io_emit(const uint16_t *durations_us, uint8_t n);
int ir_io_emitting(void);
/* Plays one data frame's line code from its bytes (rnb_irdata.h); ignored while anything plays. */
void ir_io_emit_frame(const uint8_t *bytes, uint8_t n);
/* Stops whatever plays, carrier off at once (a data frame that collided). */
void ir_io_abort(void);

#endif /* RNB_IR_IO_H */
