/* The RnB host port the emulator runs: see rnb_emu.h. */
#include "rnb_emu.h"

#include <math.h>

void rnb_emu_init(rnb_emu_t *e, uint32_t seed)
{
    rnb_sim_init(&e->sim, 0, seed);
    e->until_us = e->sim.bus.now_us;
    e->skip_idle = 1;
    e->wake_valid = 0;
    e->passes_run = e->passes_skipped = 0;
}

void rnb_emu_reset(rnb_emu_t *e, uint8_t reset_cause, uint32_t seed)
{
    rnb_sim_t *s = &e->sim;
    uint8_t dead = 0;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        dead |= (uint8_t)(s->bus.chips[k].dead << k);
    rnb_sim_init(s, dead, seed);
    if (reset_cause != RNB_RESET_CAUSE_POWER_ON)
        rnb_app_init(&s->app, &s->tof, reset_cause, s->bus.now_us);
    e->until_us = s->bus.now_us;
    rnb_emu_touch(e);
}

void rnb_emu_scene(rnb_emu_t *e, const double range_m[RNB_N_SECTORS], const int32_t cls[RNB_N_SECTORS])
{
    rnb_sim_t *s = &e->sim;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        double mm = range_m[k] * 1000.0;
        int present = cls[k] != 0 && isfinite(mm) && mm < RNB_EMU_MAX_TOF_MM;
        uint8_t r = present ? (uint8_t)lrint(mm < 0.0 ? 0.0 : mm) : 0u;
        fake_vl6180x_t *c = &s->bus.chips[k];
        if (c->target_present != present || c->target_mm != r)
            rnb_sim_set_target(s, k, (uint8_t)present, r);
    }
}

/* After a pass: the time before which every pass would have nothing to do. The core's own
 * quiet time (rnb_app_quiet_us: no decoder inside a burst or frame or holding a result, no data
 * frame queued or on air or in its guard, the next ID slot, the ring's next poll or cycle), cut
 * at the first receiver edge already in a train (a pass at or after it feeds it); none while a
 * data frame is still being turned into marks (pump() runs at every pass). */
static void note_wake(rnb_emu_t *e)
{
    rnb_sim_t *s = &e->sim;
    uint32_t now = s->bus.now_us;
    e->wake_valid = 0;
    if (s->sources_active)
        return;
    uint32_t quiet = rnb_app_quiet_us(&s->app, now);
    if (quiet == 0u)
        return;
    uint32_t wake = now + (quiet < (1u << 30) ? quiet : (1u << 30));
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        const rnb_sim_receiver_t *r = &s->rx[k];
        if (r->next >= r->marks.n)
            continue;
        uint32_t edge = r->in_mark ? r->marks.end_us[r->next] : r->marks.start_us[r->next];
        if ((int32_t)(edge - wake) < 0)
            wake = edge;
    }
    e->wake_us = wake;
    e->wake_valid = 1;
}

/* The main loop as rnb_sim.c runs it (rnb_sim_pass), one pass every RNB_EMU_LOOP_US instead
 * of 100 us: the core asks for a pass at least every millisecond (rnb_app.h), the ToF driver
 * polls every RNB_TOF_POLL_INTERVAL_US, and receiver edges carry their own time stamps. A pass
 * before the wake time (note_wake) is skipped: it would change nothing, so the clock moves on
 * through it by the same steps and every pass that acts runs at the same time. */
uint32_t rnb_emu_run(rnb_emu_t *e, uint32_t us)
{
    rnb_sim_t *s = &e->sim;
    uint32_t before = s->bursts_emitted;
    e->until_us += us;
    uint32_t end = e->until_us;
    while ((int32_t)(end - s->bus.now_us) > 0) {
        if (e->skip_idle && e->wake_valid && (int32_t)(s->bus.now_us - e->wake_us) < 0) {
            e->passes_skipped++;
        } else {
            rnb_sim_pass(s);
            e->passes_run++;
            if (e->skip_idle)
                note_wake(e);
        }
        uint32_t left = end - s->bus.now_us;
        if ((int32_t)left > 0)
            fake_bus_advance(&s->bus, left < RNB_EMU_LOOP_US ? left : RNB_EMU_LOOP_US);
    }
    return s->bursts_emitted - before;
}

uint8_t rnb_emu_own_id(const rnb_emu_t *e) { return e->sim.app.own_id; }
