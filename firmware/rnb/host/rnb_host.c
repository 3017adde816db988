/*
 * Host port of the RnB firmware core, a shared library for Python (ctypes):
 * - kobot_slave_*: the slave event interface of docs/design/contracts.md (the same names as the
 *   register file's own host port), so the conformance vectors drive this core unchanged;
 * - rnb_sim_*: the world around the board (test/rnb_sim.h): objects in front of the sensors,
 *   dead sensors, other robots' bursts, and time.
 * The board behind kobot_slave_new() has eight healthy sensors and nothing around it.
 */
#include <stdlib.h>
#include <string.h>

#include "rnb_sim.h"

void *rnb_sim_new(uint8_t dead_mask, uint32_t seed)
{
    rnb_sim_t *s = malloc(sizeof *s);
    if (s != NULL)
        rnb_sim_init(s, dead_mask, seed);
    return s;
}

void rnb_sim_free(void *s) { free(s); }
void *kobot_slave_new(void) { return rnb_sim_new(0, 1); }
void kobot_slave_free(void *s) { free(s); }

static kobot_regfile_t *rf_of(void *s) { return &((rnb_sim_t *)s)->app.rf; }

void kobot_slave_start_write(void *s) { kobot_regfile_start_write(rf_of(s)); }
void kobot_slave_rx(void *s, uint8_t b) { kobot_regfile_rx(rf_of(s), b); }
void kobot_slave_start_read(void *s) { kobot_regfile_start_read(rf_of(s)); }
uint8_t kobot_slave_tx(void *s) { return kobot_regfile_tx(rf_of(s)); }
void kobot_slave_stop(void *s) { kobot_regfile_stop(rf_of(s)); }
void kobot_slave_tick(void *s, uint32_t ms) { rnb_app_tick(&((rnb_sim_t *)s)->app, ms); }
uint32_t kobot_slave_map_size(void) { return RNB_MAP_SIZE; }

int kobot_slave_device_write(void *s, uint16_t offset, const uint8_t *data, uint32_t n)
{
    return kobot_regfile_device_write(rf_of(s), offset, data, n) ? 0 : -1;
}

void kobot_slave_published(void *s, uint8_t *out)
{
    memcpy(out, kobot_regfile_published(rf_of(s)), RNB_MAP_SIZE);
}

/* The world, for Python: thin wrappers over test/rnb_sim.h with void pointers. */
void rnb_sim_target(void *s, uint8_t sector, uint8_t present, uint8_t range_mm)
{
    rnb_sim_set_target(s, sector, present, range_mm);
}
void rnb_sim_dead(void *s, uint8_t sector, uint8_t dead) { rnb_sim_set_dead(s, sector, dead); }
void rnb_sim_burst(void *s, uint8_t sector, uint8_t id, uint32_t delay_us)
{
    rnb_sim_hear(s, sector, id, delay_us);
}
uint32_t rnb_sim_run(void *s, uint32_t us) { return rnb_sim_run_us(s, us); }
uint32_t rnb_sim_bursts_emitted(void *s) { return ((rnb_sim_t *)s)->bursts_emitted; }
uint32_t rnb_sim_address_conflicts(void *s) { return ((rnb_sim_t *)s)->bus.address_conflicts; }

/* The IR data link, for the cross-checks against kobot.controller.irlink (tests/test_irlink_firmware.py):
 * the firmware's own decoder fed marks (start, end in us), polled every 100 us as the board's
 * main loop does. Returns the frame's length with its bytes in out, or -(rnb_ird_result_t). */
int rnb_host_ird_decode(const uint32_t *start_us, const uint32_t *end_us, uint32_t n, uint8_t *out)
{
    rnb_ird_rx_t rx;
    rnb_ird_rx_init(&rx);
    if (n == 0)
        return 0;
    uint32_t next = 0;
    uint8_t in_mark = 0;
    int result = 0;
    for (uint32_t t = (start_us[0] / 100u) * 100u; t < end_us[n - 1u] + 10000u; t += 100u) {
        while (next < n) {
            uint32_t e = in_mark ? end_us[next] : start_us[next];
            if (e > t)
                break;
            rnb_ird_rx_edge(&rx, e, (uint8_t)!in_mark);
            if (in_mark)
                next++;
            in_mark = (uint8_t)!in_mark;
        }
        rnb_ird_result_t r = rnb_ird_rx_poll(&rx, t);
        if (r == RNB_IRD_FRAME) {
            memcpy(out, rx.buf, rx.len);
            result = rx.len;
        } else if (r != RNB_IRD_NONE) {
            result = -(int)r;
        }
    }
    return result;
}

/* Another robot's data frame reaches receiver `sector` of the simulated board. */
void rnb_sim_data_frame(void *s, uint8_t sector, uint8_t owner, const uint8_t *bytes, uint8_t n,
                        uint32_t delay_us)
{
    rnb_sim_hear_frame(s, sector, owner, bytes, n, delay_us);
}
uint32_t rnb_sim_frames_started(void *s) { return ((rnb_sim_t *)s)->frames_started; }
uint8_t rnb_sim_frame_on_air(void *s, uint8_t *out)
{
    rnb_sim_t *sim = s;
    memcpy(out, sim->frame_on_air.bytes, sim->frame_on_air.len);
    return sim->frame_on_air.len;
}
