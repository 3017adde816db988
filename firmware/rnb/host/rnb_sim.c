#include "rnb_sim.h"

#include <string.h>

#include "kobot_crc.h"

rnb_sim_t rnb_test_world;

/* A typical TSOP output: 150 us late at the start of a mark, 80 us at its end. */
#define SIM_TSOP_ON_US 150u
#define SIM_TSOP_OFF_US 80u
/* One pass of the firmware's main loop. */
#define SIM_LOOP_US 100u

static const vl6180x_timing_t sim_timing = {RNB_TOF_DEFAULT_CONVERGENCE_MS, RNB_TOF_DEFAULT_AVERAGING};

void rnb_sim_init(rnb_sim_t *s, uint8_t dead_mask, uint32_t seed)
{
    memset(s, 0, sizeof *s);
    fake_bus_init(&s->bus, RNB_N_SECTORS);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        s->bus.chips[k].dead = (uint8_t)((dead_mask >> k) & 1u);
    s->rng = seed ? seed : 1u;
    rnb_tof_boot(&s->tof, &s->bus.hw, &sim_timing);
    rnb_app_init(&s->app, &s->tof, RNB_RESET_CAUSE_POWER_ON, s->bus.now_us);
    rnb_app_seed(&s->app, s->rng * 2654435761u + 7u);
    s->last_tick_us = s->bus.now_us;
}

void rnb_sim_set_target(rnb_sim_t *s, uint8_t sector, uint8_t present, uint8_t range_mm)
{
    if (sector < RNB_N_SECTORS)
        fake_set_target(&s->bus, sector, present, range_mm);
}

void rnb_sim_set_dead(rnb_sim_t *s, uint8_t sector, uint8_t dead)
{
    if (sector < RNB_N_SECTORS)
        s->bus.chips[sector].dead = dead;
}

/* Drop the marks already fed; the one in progress (start fed, end not) stays first. */
static void compact(rnb_sim_receiver_t *r)
{
    uint8_t keep = (uint8_t)(r->marks.n - r->next);
    memmove(r->marks.start_us, r->marks.start_us + r->next, keep * sizeof r->marks.start_us[0]);
    memmove(r->marks.end_us, r->marks.end_us + r->next, keep * sizeof r->marks.end_us[0]);
    r->marks.n = keep;
    r->next = 0;
}

void rnb_sim_hear(rnb_sim_t *s, uint8_t sector, uint8_t id, uint32_t delay_us)
{
    if (sector >= RNB_N_SECTORS)
        return;
    rnb_sim_receiver_t *r = &s->rx[sector];
    compact(r);
    ir_add_burst(&r->marks, id, s->bus.now_us + delay_us, SIM_TSOP_ON_US, SIM_TSOP_OFF_US, 20, &s->rng);
    /* Two senders at once reach the receiver as one merged envelope. */
    ir_merge(&r->marks);
}

void rnb_sim_hear_frame(rnb_sim_t *s, uint8_t sector, uint8_t owner, const uint8_t *bytes,
                        uint8_t n, uint32_t delay_us)
{
    if (sector >= RNB_N_SECTORS || n > RNB_IRD_MAX_FRAME)
        return;
    rnb_sim_receiver_t *r = &s->rx[sector];
    for (uint8_t i = 0; i < RNB_SIM_SOURCES; i++) {
        rnb_sim_source_t *src = &r->src[i];
        if (src->active)
            continue;
        src->active = 1;
        s->sources_active++;
        src->owner = owner;
        src->len = n;
        src->stopped = 0;
        src->entry = 0;
        src->t0_us = s->bus.now_us + delay_us;
        src->entry_us = src->t0_us;
        memcpy(src->bytes, bytes, n);
        return;
    }
}

void rnb_sim_stop_frame(rnb_sim_t *s, uint8_t owner, uint32_t after_us)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        for (uint8_t i = 0; i < RNB_SIM_SOURCES; i++) {
            rnb_sim_source_t *src = &s->rx[k].src[i];
            if (src->active && src->owner == owner && !src->stopped) {
                src->stopped = 1;
                src->stop_us = src->t0_us + after_us;
            }
        }
}

/* Marks of the data frames due within PUMP_AHEAD_US go into the receiver's train. */
#define PUMP_AHEAD_US 1000u

static void pump(rnb_sim_t *s, rnb_sim_receiver_t *r, uint32_t now)
{
    int added = 0;
    for (uint8_t i = 0; i < RNB_SIM_SOURCES; i++) {
        rnb_sim_source_t *src = &r->src[i];
        uint16_t n_entries = (uint16_t)RNB_IRD_ENTRIES(src->len);
        while (src->active && (int32_t)(src->entry_us - (now + PUMP_AHEAD_US)) <= 0) {
            if (src->entry >= n_entries ||
                (src->stopped && (int32_t)(src->entry_us - src->stop_us) >= 0)) {
                src->active = 0;
                s->sources_active--;
                break;
            }
            uint32_t units = rnb_ird_units(src->bytes, src->len, src->entry);
            if ((src->entry & 1u) == 0 && r->marks.n < IR_MAX_MARKS) {
                if (!added)
                    compact(r);
                added = 1;
                int32_t shift = 0;
                /* noise on what others send; the board's own leak is its own carrier anyway */
                if (src->owner != RNB_SIM_OWN && src->entry >= 2u && src->entry + 1u < n_entries &&
                    s->symbol_error_ppm &&
                    ir_rand(&s->rng) % 1000000u < s->symbol_error_ppm) {
                    shift = (ir_rand(&s->rng) & 1u) ? (int32_t)RNB_IR_T_US : -(int32_t)RNB_IR_T_US;
                    s->symbol_errors++;
                }
                uint32_t start = (uint32_t)((int32_t)src->entry_us + shift);
                r->marks.start_us[r->marks.n] = start + SIM_TSOP_ON_US;
                r->marks.end_us[r->marks.n] = start + units * RNB_IR_T_US + SIM_TSOP_OFF_US;
                r->marks.n++;
            }
            src->entry_us += units * RNB_IR_T_US;
            src->entry++;
        }
    }
    if (added)
        ir_merge(&r->marks);
}

void rnb_sim_feed_receivers(rnb_sim_t *s, uint32_t now)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        rnb_sim_receiver_t *r = &s->rx[k];
        if (s->sources_active)
            pump(s, r, now);
        while (r->next < r->marks.n) {
            uint32_t edge = r->in_mark ? r->marks.end_us[r->next] : r->marks.start_us[r->next];
            if ((int32_t)(edge - now) > 0)
                break;
            rnb_app_ir_edge(&s->app, k, edge, r->in_mark ? 0 : 1);
            if (r->in_mark)
                r->next++;
            r->in_mark = (uint8_t)!r->in_mark;
        }
    }
}

uint8_t rnb_sim_pass(rnb_sim_t *s)
{
    uint32_t now = s->bus.now_us;
    rnb_sim_feed_receivers(s, now);
    switch (rnb_app_ir_poll(&s->app, now)) {
    case RNB_APP_IR_BURST:
        s->bursts_emitted++;
        /* Our own burst leaks into our receivers; the core must not hear itself. */
        for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
            rnb_sim_hear(s, k, s->app.own_id, 0);
        break;
    case RNB_APP_IR_DATA: {
        uint8_t n;
        const uint8_t *f = rnb_app_data_frame(&s->app, &n);
        s->frame_on_air.len = n;
        memcpy(s->frame_on_air.bytes, f, n);
        s->frames_started++;
        s->frame_started_us = now;
        for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
            rnb_sim_hear_frame(s, k, RNB_SIM_OWN, f, n, 0);
        break;
    }
    case RNB_APP_IR_ABORT:
        s->frames_aborted++;
        s->frame_aborted_us = now;
        rnb_sim_stop_frame(s, RNB_SIM_OWN, now - s->frame_started_us);
        break;
    default:
        break;
    }
    if (!rnb_tof_step(&s->tof))
        return 0;
    uint32_t t = s->bus.now_us;
    rnb_app_scan_done(&s->app, t);
    rnb_app_tick(&s->app, (t - s->last_tick_us) / 1000u);
    s->last_tick_us += ((t - s->last_tick_us) / 1000u) * 1000u;
    return 1;
}

/* The first receiver edge after now (an interrupt on the board), if one is before `until`. */
static uint32_t next_edge_before(rnb_sim_t *s, uint32_t now, uint32_t until)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        rnb_sim_receiver_t *r = &s->rx[k];
        if (s->sources_active)
            pump(s, r, until);
        if (r->next >= r->marks.n)
            continue;
        uint32_t edge = r->in_mark ? r->marks.end_us[r->next] : r->marks.start_us[r->next];
        if ((int32_t)(edge - now) > 0 && (int32_t)(edge - until) < 0)
            until = edge;
    }
    return until;
}

/* How long the loop waits after a pass: one pass of work, or asleep until the next SysTick
 * (whole milliseconds of the bus clock) or receiver edge. */
static uint32_t after_pass_us(rnb_sim_t *s)
{
    uint32_t now = s->bus.now_us;
    if (!s->sleep_when_quiet || rnb_app_quiet_us(&s->app, now) <= RNB_APP_SLEEP_MIN_US)
        return SIM_LOOP_US;
    s->sleeps++;
    uint32_t tick = now - now % 1000u + 1000u;
    return next_edge_before(s, now, tick) - now;
}

uint32_t rnb_sim_run_us(rnb_sim_t *s, uint32_t us)
{
    uint32_t end = s->bus.now_us + us, scans = 0;
    while ((int32_t)(end - s->bus.now_us) > 0) {
        scans += rnb_sim_pass(s);
        s->passes++;
        fake_bus_advance(&s->bus, after_pass_us(s));
    }
    return scans;
}

void rnb_sim_master_write(rnb_sim_t *s, uint8_t ptr, const uint8_t *data, uint8_t n_with_crc)
{
    kobot_regfile_t *rf = &s->app.rf;
    kobot_regfile_start_write(rf);
    kobot_regfile_rx(rf, ptr);
    uint8_t sealed[64];
    memcpy(sealed, data, n_with_crc);
    kobot_block_seal(RNB_I2C_ADDRESS, ptr, sealed, n_with_crc);
    for (uint8_t i = 0; i < n_with_crc; i++)
        kobot_regfile_rx(rf, sealed[i]);
    kobot_regfile_stop(rf);
}

void rnb_sim_master_read(rnb_sim_t *s, uint8_t ptr, uint8_t *out, uint8_t n)
{
    kobot_regfile_t *rf = &s->app.rf;
    kobot_regfile_start_write(rf);
    kobot_regfile_rx(rf, ptr);
    kobot_regfile_start_read(rf);
    for (uint8_t i = 0; i < n; i++)
        out[i] = kobot_regfile_tx(rf);
    kobot_regfile_stop(rf);
}
