/*
 * The RnB host port the emulator runs: the firmware core (ring, IR identification, sectors,
 * register file) in its main loop (rnb_sim.h) against register-level VL6180X fakes and
 * receiver pulse trains, fed from the world:
 *
 *   ToF        - per sector the range the world reports (mm from the sensor face) as the fake
 *                chip's target; nothing within the chip's 255 mm reach is empty space
 *   IR         - another robot's burst, when its core starts one, reaches the receiver of the
 *                sector that robot is seen in (rnb_emu_hear)
 *   dead ToF   - a sensor that stops answering (the driver takes it out of service, retries)
 *   reset      - rnb_emu_reset() re-boots the ring and re-runs the core's init with the cause
 */
#ifndef RNB_EMU_H
#define RNB_EMU_H

#include <stdint.h>

#include "rnb_sim.h"

#define RNB_EMU_MAX_TOF_MM 255.0
#define RNB_EMU_LOOP_US 500u

typedef struct {
    rnb_sim_t sim;
    uint32_t until_us; /* the world's time on the board's clock: runs end here, not later */
    /* Idle passes skipped (rnb_emu_run): after a pass, no pass before wake_us has anything to
     * do (rnb_app_quiet_us, no receiver edge due, no data frame arriving), so the loop only
     * moves the clock on through them; wake_valid is cleared by anything from outside the
     * board (rnb_emu_touch). skip_idle 0 runs every pass (the reference the tests compare). */
    uint8_t skip_idle, wake_valid;
    uint32_t wake_us;
    uint32_t passes_run, passes_skipped;
} rnb_emu_t;

void rnb_emu_init(rnb_emu_t *e, uint32_t seed);
void rnb_emu_reset(rnb_emu_t *e, uint8_t reset_cause, uint32_t seed);
/* range_m: per sector the range of the nearest object; cls: 0 nothing, else something. */
void rnb_emu_scene(rnb_emu_t *e, const double range_m[RNB_N_SECTORS], const int32_t cls[RNB_N_SECTORS]);
/* Runs the main loop for us more microseconds of world time; returns the bursts the board
 * started. A bus transaction that ends past a run's end is paid back by the next run, so the
 * board's clock keeps the world's pace. */
uint32_t rnb_emu_run(rnb_emu_t *e, uint32_t us);
uint8_t rnb_emu_own_id(const rnb_emu_t *e);
/* Something reached the board from outside (a burst or frame heard, a bus transaction, a
 * scene, a fault): the next pass runs. */
static inline void rnb_emu_touch(rnb_emu_t *e) { e->wake_valid = 0; }

#endif /* RNB_EMU_H */
