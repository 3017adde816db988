/*
 * The RnB firmware core: ties the sensor ring, the IR identification and the sector logic to the
 * register map (firmware/common/generated/rnb_map.h) served by the spec-driven register file.
 * Portable: no hardware access; the board layer (board) and the host port (host) feed it
 * time, receiver edges and bus events.
 *
 * Main-loop contract (the board masks the I2C slave interrupts around rnb_app_scan_done and
 * rnb_app_tick, which touch the register images):
 *   - every receiver edge, in time order:  rnb_app_ir_edge()
 *   - at least every millisecond:           rnb_app_ir_poll() -> RNB_APP_IR_BURST: start the burst
 *                                           in app->burst; RNB_APP_IR_DATA: start the data frame
 *                                           rnb_app_data_frame() (rnb_ird_units); RNB_APP_IR_ABORT:
 *                                           stop the data frame on air
 *   - after each full ring refresh:          rnb_app_scan_done(), then rnb_app_tick(ms since last)
 *   - between passes it may sleep until an interrupt while rnb_app_quiet_us() > RNB_APP_SLEEP_MIN_US
 * One tick per scan: the telemetry seq counts scans, and the heartbeat is checked at scan rate.
 */
#ifndef RNB_APP_H
#define RNB_APP_H

#include <stdint.h>

#include "kobot_regfile.h"
#include "rnb_ir.h"
#include "rnb_link.h"
#include "rnb_map.h"
#include "rnb_sectors.h"
#include "rnb_tof.h"

#define RNB_FW_MAJOR 0u
#define RNB_FW_MINOR 1u
#define RNB_FW_PATCH 0u
#define RNB_HW_REV 1u

typedef struct {
    kobot_regfile_t rf;
    uint8_t storage[KOBOT_REGFILE_STORAGE_BYTES(RNB_MAP_SIZE)];
    rnb_sectors_t sectors;
    rnb_ir_rx_t rx[RNB_N_SECTORS];
    rnb_ir_tx_t tx;
    rnb_link_t link;            /* the IR data link (rnb_link.h) */
    uint32_t burst_until_us;    /* own ID burst on air until then */
    rnb_tof_t *tof;             /* NULL when the core runs without a sensor ring (vectors) */
    rnb_config_t applied;       /* configuration block as last applied */
    uint8_t emitter_enable;
    uint8_t own_id;
    uint16_t burst_us[RNB_IR_BURST_DURATIONS]; /* the burst to play when ir_poll returns 1 */
    uint8_t burst_len;
    uint32_t uptime_ms;
    uint32_t now_ms;            /* for robot hold times: follows the microsecond clock */
    uint32_t last_us;
    uint32_t us_remainder;
    uint32_t last_bus_errors;
} rnb_app_t;

/* reset_cause: rnb_reset_cause_t, from the board's reset flags. */
void rnb_app_init(rnb_app_t *app, rnb_tof_t *tof, uint8_t reset_cause, uint32_t now_us);

void rnb_app_ir_edge(rnb_app_t *app, uint8_t sector, uint32_t t_us, uint8_t mark);

enum { RNB_APP_IR_NONE = 0, RNB_APP_IR_BURST = 1, RNB_APP_IR_DATA = 2, RNB_APP_IR_ABORT = 3 };

/* Runs the decoders' time-outs and the emission schedules (ID bursts and data frames); returns
 * what the emitter must do now (RNB_APP_IR_*). */
int rnb_app_ir_poll(rnb_app_t *app, uint32_t now_us);

/* Microseconds from now_us during which rnb_app_ir_poll has nothing to do unless an edge
 * arrives (0: poll as often as possible): no decoder inside a burst or frame or holding a
 * result, no data frame queued, sending or in its guard, no own ID burst in its guard; then
 * the time to the next ID slot (UINT32_MAX with emission off). A board may sleep until an
 * interrupt for that long; edges come by interrupt and wake it. */
uint32_t rnb_app_ir_quiet_us(const rnb_app_t *app, uint32_t now_us);

/* The shorter of rnb_app_ir_quiet_us and the ring's rnb_tof_quiet_us: how long the main loop
 * has nothing to do but wait for an interrupt. */
uint32_t rnb_app_quiet_us(const rnb_app_t *app, uint32_t now_us);

/* A main loop sleeps (WFI) after a pass only while rnb_app_quiet_us exceeds this: the SysTick
 * period (1 ms) plus a pass and the wake-up, so a tick always wakes it before anything is due
 * and every action runs at the pass it ran at when the loop spun. */
#define RNB_APP_SLEEP_MIN_US 1200u

/* The data frame RNB_APP_IR_DATA starts: its bytes and length (play with rnb_ird_units). */
const uint8_t *rnb_app_data_frame(const rnb_app_t *app, uint8_t *len);

/* Seeds the data link's back-off generator: the host ports pass the run's seed, the board
 * keeps its boot time; a new robot ID is mixed in when it is configured. */
void rnb_app_seed(rnb_app_t *app, uint32_t seed);

/* Classifies the ring's latest samples and writes telemetry and legacy window (working image). */
void rnb_app_scan_done(rnb_app_t *app, uint32_t now_us);

/* Applies configuration and command, sets the status flags, publishes (heartbeat + snapshot). */
void rnb_app_tick(rnb_app_t *app, uint32_t ms);

/* I2C slave health from the board: bus errors and peripheral resets (cumulative counts). */
void rnb_app_set_bus_health(rnb_app_t *app, uint32_t bus_errors, uint32_t peripheral_resets);

/* Bearing in the map's unit (mrad, -pi..pi) from hundredths of a degree counter-clockwise. */
int16_t rnb_bearing_mrad(uint16_t bearing_cdeg);

#endif /* RNB_APP_H */
