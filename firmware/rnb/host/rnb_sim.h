/*
 * The world around one RnB board for tests: the firmware core (ring, IR, sectors, register
 * file) running its main loop against the register-level sensor fakes and generated receiver
 * outputs, in simulated time. Used by the C tests, the host library for Python and the
 * emulator's RnB port (rnb_emu.c), which steps the same main loop with a coarser pass.
 */
#ifndef RNB_SIM_H
#define RNB_SIM_H

#include <stdint.h>

#include "fake_vl6180x.h"
#include "ir_trains.h"
#include "rnb_app.h"

/* A data frame reaching a receiver: its marks go into the receiver's train a little ahead of
 * time (rnb_sim_feed_receivers), so a 0.4 s frame needs no 233-mark buffer. */
#define RNB_SIM_SOURCES 3u
#define RNB_SIM_OWN 0xFFu /* owner of the board's own frame leaking into its receivers */
typedef struct {
    uint8_t active;
    uint8_t owner;        /* the sending robot (swarm index), RNB_SIM_OWN for the board itself */
    uint8_t len;
    uint8_t stopped;      /* the sender aborted: no mark starts at or after stop_us */
    uint16_t entry;       /* next line-code entry to turn into a mark */
    uint32_t entry_us;    /* its start, on this board's clock */
    uint32_t t0_us;
    uint32_t stop_us;
    uint8_t bytes[RNB_IRD_MAX_FRAME];
} rnb_sim_source_t;

typedef struct {
    ir_marks_t marks;
    uint8_t next;
    uint8_t in_mark;
    rnb_sim_source_t src[RNB_SIM_SOURCES];
} rnb_sim_receiver_t;

typedef struct {
    fake_bus_t bus;
    rnb_tof_t tof;
    rnb_app_t app;
    rnb_sim_receiver_t rx[RNB_N_SECTORS];
    uint8_t sources_active; /* data frames arriving, over every receiver (rx[].src[].active) */
    uint32_t rng;
    uint32_t last_tick_us;
    uint32_t bursts_emitted;
    /* the board's data frames: started and aborted (the swarm passes them on) */
    uint32_t frames_started, frames_aborted;
    rnb_ird_frame_t frame_on_air;
    uint32_t frame_started_us, frame_aborted_us;
    /* link faults: per mark of a data frame, probability (parts per million) that the receiver
     * sees it one unit T early or late (two symbols change: a CRC error) */
    uint32_t symbol_error_ppm;
    uint32_t symbol_errors;
    /* the board's sleep (board/main.c): after a pass with rnb_app_quiet_us above
     * RNB_APP_SLEEP_MIN_US the loop waits for the next interrupt (the 1 ms SysTick or a
     * receiver edge) instead of its next pass; passes and sleeps are counted */
    uint8_t sleep_when_quiet;
    uint32_t passes, sleeps;
} rnb_sim_t;

/* Boots the board: sensors whose bit is set in dead_mask never answer. */
void rnb_sim_init(rnb_sim_t *s, uint8_t dead_mask, uint32_t seed);
void rnb_sim_set_target(rnb_sim_t *s, uint8_t sector, uint8_t present, uint8_t range_mm);
void rnb_sim_set_dead(rnb_sim_t *s, uint8_t sector, uint8_t dead);
/* Another robot's burst reaches receiver `sector`, starting delay_us from now. */
void rnb_sim_hear(rnb_sim_t *s, uint8_t sector, uint8_t id, uint32_t delay_us);
/* Another robot's data frame reaches receiver `sector`, starting delay_us from now; owner names
 * the sender for rnb_sim_stop_frame. A receiver holds RNB_SIM_SOURCES frames at once (more
 * are not heard). */
void rnb_sim_hear_frame(rnb_sim_t *s, uint8_t sector, uint8_t owner, const uint8_t *bytes,
                        uint8_t n, uint32_t delay_us);
/* The owner's frame stops after_us after its start (the sender aborted it). */
void rnb_sim_stop_frame(rnb_sim_t *s, uint8_t owner, uint32_t after_us);
/* Hand the receivers every IR edge due by `now` (the main loop does it before each pass). */
void rnb_sim_feed_receivers(rnb_sim_t *s, uint32_t now);
/* One pass of the firmware's main loop at the bus's current time (receivers fed, own burst
 * sent, ToF ring stepped, a finished scan published and the tick advanced); the caller moves
 * time on. Returns 1 when the pass published a scan. */
uint8_t rnb_sim_pass(rnb_sim_t *s);
/* Runs the firmware main loop for us microseconds; returns the scans published. */
uint32_t rnb_sim_run_us(rnb_sim_t *s, uint32_t us);

/* The master's side of the bus: one block write (CRC appended) and one read. */
void rnb_sim_master_write(rnb_sim_t *s, uint8_t ptr, const uint8_t *data, uint8_t n_with_crc);
void rnb_sim_master_read(rnb_sim_t *s, uint8_t ptr, uint8_t *out, uint8_t n);

/* One world for all C tests: static, so the QEMU image (netduino2, 32 KB used) keeps it off the stack. */
extern rnb_sim_t rnb_test_world;

#endif /* RNB_SIM_H */
