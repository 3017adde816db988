/*
 * The emulated boards of a whole swarm: every robot's LLC and RnB firmware core, built for the
 * host from firmware/ (the cores, the register file, the generated maps, each board's host
 * port), behind one small C ABI that Python drives through ctypes (kobot.emulator.native).
 *
 * One call, kb_step(), runs one 20 ms tick of every board of every robot: the RnB cores' main
 * loops in lock-step slices (so that a burst one robot's core starts reaches the robots that see
 * it within the slice), then one control cycle of every LLC core. The bus side (kb_start_write
 * .. kb_stop) is the register file's slave event interface, per board.
 *
 * Boards: 0 = LLC, 1 = RnB.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "kobot_regfile.h"
#include "llc_host.h"
#include "llc_map.h"
#include "rnb_emu.h"
#include "rnb_map.h"

#define KB_ABI_VERSION 5u /* 2: kb_motor_*; 3: kb_transfer; 4: the IR data link (kb_rnb_ir_*);
                            5: kb_rnb_skip_idle, kb_rnb_passes, kb_rnb_clock */
#define KB_LLC 0u
#define KB_RNB 1u
#define KB_TICK_MS 20u
/* IR bursts cross between robots at the end of each slice: at most this late (a burst lasts
 * 9.3..12.9 ms, the receivers' own delay is 150 us). */
#define KB_RNB_SLICE_US 1000u

typedef struct {
    uint32_t n;
    llc_host_t *llc;
    rnb_emu_t *rnb;
    uint32_t *seed;
    uint32_t resets;
    uint32_t *frames_seen, *aborts_seen; /* each robot's data frames already passed on */
} kb_swarm_t;

uint32_t kb_abi_version(void) { return KB_ABI_VERSION; }
uint32_t kb_map_size(uint32_t board) { return board == KB_LLC ? LLC_MAP_SIZE : RNB_MAP_SIZE; }

kb_swarm_t *kb_new(uint32_t n, const uint32_t *seeds, float adc_noise_counts)
{
    kb_swarm_t *sw = calloc(1, sizeof *sw);
    if (sw == NULL)
        return NULL;
    sw->n = n;
    sw->llc = calloc(n ? n : 1u, sizeof *sw->llc);
    sw->rnb = calloc(n ? n : 1u, sizeof *sw->rnb);
    sw->seed = calloc(n ? n : 1u, sizeof *sw->seed);
    sw->frames_seen = calloc(n ? n : 1u, sizeof *sw->frames_seen);
    sw->aborts_seen = calloc(n ? n : 1u, sizeof *sw->aborts_seen);
    if (sw->llc == NULL || sw->rnb == NULL || sw->seed == NULL || sw->frames_seen == NULL ||
        sw->aborts_seen == NULL) {
        free(sw->llc);
        free(sw->rnb);
        free(sw->seed);
        free(sw->frames_seen);
        free(sw->aborts_seen);
        free(sw);
        return NULL;
    }
    for (uint32_t i = 0; i < n; i++) {
        sw->seed[i] = seeds ? seeds[i] : i + 1u;
        llc_host_init(&sw->llc[i], sw->seed[i], adc_noise_counts);
        rnb_emu_init(&sw->rnb[i], sw->seed[i] * 2654435761u + 1u);
    }
    return sw;
}

void kb_free(kb_swarm_t *sw)
{
    if (sw == NULL)
        return;
    free(sw->llc);
    free(sw->rnb);
    free(sw->seed);
    free(sw->frames_seen);
    free(sw->aborts_seen);
    free(sw);
}

static kobot_regfile_t *rf_of(kb_swarm_t *sw, uint32_t i, uint32_t board)
{
    return board == KB_LLC ? &sw->llc[i].core.rf : &sw->rnb[i].sim.app.rf;
}

/* ---- bus side: the slave event interface of one board */
void kb_start_write(kb_swarm_t *sw, uint32_t i, uint32_t b) { kobot_regfile_start_write(rf_of(sw, i, b)); }
void kb_rx(kb_swarm_t *sw, uint32_t i, uint32_t b, uint8_t byte) { kobot_regfile_rx(rf_of(sw, i, b), byte); }
void kb_start_read(kb_swarm_t *sw, uint32_t i, uint32_t b) { kobot_regfile_start_read(rf_of(sw, i, b)); }
uint8_t kb_tx(kb_swarm_t *sw, uint32_t i, uint32_t b) { return kobot_regfile_tx(rf_of(sw, i, b)); }
void kb_stop(kb_swarm_t *sw, uint32_t i, uint32_t b) { kobot_regfile_stop(rf_of(sw, i, b)); }

void kb_rx_many(kb_swarm_t *sw, uint32_t i, uint32_t b, const uint8_t *data, uint32_t n)
{
    kobot_regfile_t *rf = rf_of(sw, i, b);
    for (uint32_t k = 0; k < n; k++)
        kobot_regfile_rx(rf, data[k]);
}

void kb_tx_many(kb_swarm_t *sw, uint32_t i, uint32_t b, uint8_t *out, uint32_t n)
{
    kobot_regfile_t *rf = rf_of(sw, i, b);
    for (uint32_t k = 0; k < n; k++)
        out[k] = kobot_regfile_tx(rf);
}

/* One whole transaction in one call: START, the n_write bytes written, then (when n_read > 0)
 * a repeated START and n_read bytes read, STOP: the same events as kb_start_write .. kb_stop. */
void kb_transfer(kb_swarm_t *sw, uint32_t i, uint32_t b, const uint8_t *write, uint32_t n_write,
                 uint8_t *out, uint32_t n_read)
{
    kobot_regfile_t *rf = rf_of(sw, i, b);
    kobot_regfile_start_write(rf);
    for (uint32_t k = 0; k < n_write; k++)
        kobot_regfile_rx(rf, write[k]);
    if (n_read) {
        kobot_regfile_start_read(rf);
        for (uint32_t k = 0; k < n_read; k++)
            out[k] = kobot_regfile_tx(rf);
    }
    kobot_regfile_stop(rf);
}

int kb_device_write(kb_swarm_t *sw, uint32_t i, uint32_t b, uint16_t offset, const uint8_t *data,
                    uint32_t n)
{
    return kobot_regfile_device_write(rf_of(sw, i, b), offset, data, n) ? 0 : -1;
}

void kb_published(kb_swarm_t *sw, uint32_t i, uint32_t b, uint8_t *out)
{
    kobot_regfile_t *rf = rf_of(sw, i, b);
    memcpy(out, kobot_regfile_published(rf), rf->map->map_size);
}

/* The register file alone, as the map's power-on image (the conformance vectors start there):
 * the core keeps running around it. */
void kb_rf_reinit(kb_swarm_t *sw, uint32_t i, uint32_t b)
{
    kobot_regfile_t *rf = rf_of(sw, i, b);
    kobot_apply_fn apply = rf->on_apply;
    kobot_timeout_fn timeout = rf->on_timeout;
    void *ctx = rf->ctx;
    uint8_t *storage = rf->working;
    const kobot_map_t *map = rf->map;
    kobot_regfile_init(rf, map, storage, b == KB_LLC ? LLC_STATUS_STICKY_MASK : RNB_STATUS_STICKY_MASK);
    rf->on_apply = apply;
    rf->on_timeout = timeout;
    rf->ctx = ctx;
}

void kb_rf_tick(kb_swarm_t *sw, uint32_t i, uint32_t b, uint32_t ms) { kobot_regfile_tick(rf_of(sw, i, b), ms); }

/* ---- power: a board reset re-runs the core's init with the cause (llc/rnb_reset_cause_t) */
void kb_reset(kb_swarm_t *sw, uint32_t i, uint32_t b, uint8_t cause)
{
    sw->resets++;
    if (b == KB_LLC)
        llc_host_reset(&sw->llc[i], cause);
    else {
        rnb_emu_reset(&sw->rnb[i], cause, sw->seed[i] * 2654435761u + sw->resets);
        sw->frames_seen[i] = sw->aborts_seen[i] = 0;
    }
}

/* ---- one tick of every board */

/* Robot i's IR emission reaches every robot j that sees i, in the sector it sees i in: the
 * world's sectors hold the nearest object within the RnB's reach, so range, bearing and line
 * of sight (a nearer robot or a wall in the sector hides the farther robot) come with them. */
static void pass_on(kb_swarm_t *sw, uint32_t i, uint32_t bursts, const int32_t *rnb_class,
                    const int32_t *rnb_other)
{
    rnb_sim_t *from = &sw->rnb[i].sim;
    int started = from->frames_started != sw->frames_seen[i] && from->frame_on_air.len != 0u;
    int aborted = from->frames_aborted != sw->aborts_seen[i];
    sw->frames_seen[i] = from->frames_started;
    sw->aborts_seen[i] = from->frames_aborted;
    if (!bursts && !started && !aborted)
        return;
    uint8_t id = rnb_emu_own_id(&sw->rnb[i]);
    for (uint32_t j = 0; j < sw->n; j++) {
        if (j == i)
            continue;
        rnb_sim_t *to = &sw->rnb[j].sim;
        /* what reaches j wakes its loop: its next pass runs (rnb_emu_run) */
        if (aborted) {
            rnb_sim_stop_frame(to, (uint8_t)i, from->frame_aborted_us - from->frame_started_us);
            rnb_emu_touch(&sw->rnb[j]);
        }
        for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
            uint32_t at = j * RNB_N_SECTORS + k;
            if (rnb_class[at] != RNB_SECTOR_CLASS_ROBOT || rnb_other[at] != (int32_t)i)
                continue;
            rnb_emu_touch(&sw->rnb[j]);
            if (bursts)
                rnb_sim_hear(to, k, id, 0);
            if (started)
                rnb_sim_hear_frame(to, k, (uint8_t)i, from->frame_on_air.bytes,
                                   from->frame_on_air.len, 0);
        }
    }
}

void kb_step(kb_swarm_t *sw, const double *travel_m, const double *floor, const double *rnb_range_m,
             const int32_t *rnb_class, const int32_t *rnb_other, double *moved_m)
{
    const uint32_t n = sw->n;
    for (uint32_t i = 0; i < n; i++) {
        /* since the last tick: the Pi's transactions, faults, resets, a new scene */
        rnb_emu_touch(&sw->rnb[i]);
        rnb_emu_scene(&sw->rnb[i], &rnb_range_m[i * RNB_N_SECTORS], &rnb_class[i * RNB_N_SECTORS]);
    }
    for (uint32_t t = 0; t < KB_TICK_MS * 1000u; t += KB_RNB_SLICE_US)
        for (uint32_t i = 0; i < n; i++)
            pass_on(sw, i, rnb_emu_run(&sw->rnb[i], KB_RNB_SLICE_US), rnb_class, rnb_other);
    for (uint32_t i = 0; i < n; i++)
        llc_host_cycle(&sw->llc[i], &travel_m[2 * i], &floor[4 * i], &moved_m[2 * i]);
}

/* The IR data link's fault: per mark of a data frame, the probability (ppm) that robot i's
 * receivers see it one unit T off (a symbol error); and the errors made so far. */
void kb_rnb_ir_symbol_error_ppm(kb_swarm_t *sw, uint32_t i, uint32_t ppm) { sw->rnb[i].sim.symbol_error_ppm = ppm; }
uint32_t kb_rnb_ir_symbol_errors(kb_swarm_t *sw, uint32_t i) { return sw->rnb[i].sim.symbol_errors; }
uint32_t kb_rnb_ir_frames(kb_swarm_t *sw, uint32_t i) { return sw->rnb[i].sim.frames_started; }
uint32_t kb_rnb_ir_aborts(kb_swarm_t *sw, uint32_t i) { return sw->rnb[i].sim.frames_aborted; }

/* ---- the hardware around the cores, and faults */
void kb_llc_encoder_stuck(kb_swarm_t *sw, uint32_t i, uint32_t side, int on) { sw->llc[i].encoder_stuck[side & 1u] = (uint8_t)(on != 0); }
void kb_llc_stall(kb_swarm_t *sw, uint32_t i, uint32_t side, int on) { sw->llc[i].motor[side & 1u].stalled = on != 0; }
void kb_llc_noise_burst(kb_swarm_t *sw, uint32_t i, uint32_t cycles, float gain)
{
    sw->llc[i].noise_burst_cycles = cycles;
    sw->llc[i].noise_gain = gain;
}
uint32_t kb_llc_noise_burst_left(kb_swarm_t *sw, uint32_t i) { return sw->llc[i].noise_burst_cycles; }
void kb_llc_ultrasonic(kb_swarm_t *sw, uint32_t i, uint16_t mm) { sw->llc[i].ultrasonic_range_mm = mm; }
float kb_llc_track_speed(kb_swarm_t *sw, uint32_t i, uint32_t side) { return sw->llc[i].motor[side & 1u].speed_m_s; }
void kb_rnb_dead(kb_swarm_t *sw, uint32_t i, uint32_t sector, int dead)
{
    rnb_sim_set_dead(&sw->rnb[i].sim, (uint8_t)sector, (uint8_t)(dead != 0));
}
int kb_rnb_emitting(kb_swarm_t *sw, uint32_t i) { return sw->rnb[i].sim.app.emitter_enable; }
int kb_rnb_own_id(kb_swarm_t *sw, uint32_t i) { return rnb_emu_own_id(&sw->rnb[i]); }
/* The floor sensors' response the host port models: raw ADC over black and over white. */
void kb_llc_floor_response_adc(float *black, float *white)
{
    *black = LLC_HOST_FLOOR_BLACK_ADC;
    *white = LLC_HOST_FLOOR_WHITE_ADC;
}
uint32_t kb_rnb_bursts(kb_swarm_t *sw, uint32_t i) { return sw->rnb[i].sim.bursts_emitted; }
/* The RnB main loop's idle passes skipped (1, the default) or all run (0: the reference), and
 * the passes run and skipped so far. */
void kb_rnb_skip_idle(kb_swarm_t *sw, uint32_t i, int on)
{
    sw->rnb[i].skip_idle = (uint8_t)(on != 0);
    rnb_emu_touch(&sw->rnb[i]);
}
void kb_rnb_passes(kb_swarm_t *sw, uint32_t i, uint32_t *run, uint32_t *skipped)
{
    *run = sw->rnb[i].passes_run;
    *skipped = sw->rnb[i].passes_skipped;
}
/* When the board's loop acted: its clock (microseconds, bus time included), the sensor-bus
 * transactions, the ring's refreshes and when the last one started (us). */
void kb_rnb_clock(kb_swarm_t *sw, uint32_t i, uint32_t out[4])
{
    const rnb_sim_t *s = &sw->rnb[i].sim;
    out[0] = s->bus.now_us;
    out[1] = s->bus.transactions;
    out[2] = s->tof.cycles;
    out[3] = s->tof.cycle_start_us;
}

/* The one motor/track model (firmware/llc_bluepill/host/motor_model.c) on its own, for a board
 * whose firmware is not one of the cores above (the flashed LLC image on the emulated STM32F103,
 * kobot.emulator.stm32): the caller reads the bridge's pins and passes the duty and brake. */
motor_model_t *kb_motor_new(void)
{
    motor_model_t *m = calloc(1, sizeof *m);
    if (m != NULL) {
        motor_model_init(m, 0);
    }
    return m;
}
void kb_motor_free(motor_model_t *m) { free(m); }
/* dt_s is integrated in 1 ms steps; returns the distance the track moved (metres). */
float kb_motor_step(motor_model_t *m, float duty, int brake, float dt_s)
{
    return motor_model_step(m, duty, brake, dt_s);
}
float kb_motor_speed(const motor_model_t *m) { return m->speed_m_s; }
double kb_motor_position(const motor_model_t *m) { return m->position_m; }
void kb_motor_stall(motor_model_t *m, int on) { m->stalled = on != 0; }
