/*
 * The ring of eight VL6180X sensors: boot-time addressing through the shutdown (GPIO0/CE) lines
 * and the measurement schedule.
 *
 * Addressing: every VL6180X wakes up at 0x29 and forgets any other address when shut down, so
 * at boot all eight are held in shutdown and released one at a time; each is moved to
 * RNB_TOF_BASE_ADDRESS + sector before the next one wakes. A sensor that does not answer is put
 * back into shutdown (so it cannot sit on 0x29 and collide with the next one), flagged in
 * fault_mask, and its sector reads "no data"; the other sectors keep working. Faulted sensors
 * are retried one at a time every RNB_TOF_RETRY_US.
 *
 * Schedule: two groups, the even sectors {0, 2, 4, 6} then the odd ones {1, 3, 5, 7}. Sensors of
 * one group are 90 degrees apart, so their emitter cones (about 25 degrees) do not overlap and
 * they range concurrently without seeing each other's pulses; adjacent sensors never fire at once.
 * One group takes at most pre-calibration (3.2 ms) + max convergence + readout averaging + the bus
 * traffic and polling slack; with the default timing (12 ms convergence, averaging 48 -> 4.4 ms)
 * rnb_tof_worst_case_cycle_us() bounds a full ring refresh at 46 ms (every sector empty, every
 * sensor running to its convergence limit): >= 21.7 Hz, 22 Hz measured against the fake sensors.
 * Targets that return early end a group early (45 Hz with a target in every sector).
 */
#ifndef RNB_TOF_H
#define RNB_TOF_H

#include <stdint.h>

#include "kobot_robot.h"
#include "rnb_i2c_master.h"
#include "vl6180x.h"

#define RNB_N_SECTORS KOBOT_RNB_SECTORS /* protocol/robot.toml */
#define RNB_TOF_BASE_ADDRESS 0x30u
/* The VL6180X needs up to 1 ms after CE rises before it answers (datasheet tBOOT). */
#define RNB_TOF_BOOT_US 1000u
#define RNB_TOF_BOOT_TRIES 3u
/* Consecutive failed transactions that take a sensor out of service. */
#define RNB_TOF_MAX_ERRORS 3u
#define RNB_TOF_RETRY_US 1000000u
/* Margin over the worst-case measurement before a silent sensor counts as an error. */
#define RNB_TOF_TIMEOUT_MARGIN_US 5000u
/* Between two status polls of a running group: keeps the bus free for other work. */
#define RNB_TOF_POLL_INTERVAL_US 500u

#define RNB_TOF_DEFAULT_CONVERGENCE_MS 12u
#define RNB_TOF_DEFAULT_AVERAGING 48u

typedef struct {
    rnb_i2c_master_t bus;
    void *ctx;
    /* Drives the shutdown (GPIO0/CE) line of one sensor: 1 = running, 0 = held in shutdown. */
    void (*set_enable)(void *ctx, uint8_t sensor, uint8_t enable);
    void (*delay_us)(void *ctx, uint32_t us);
    uint32_t (*now_us)(void *ctx);
    /* Called by the boot after each sensor is brought up (or given up on), so that booting the
     * whole ring cannot outlast the independent watchdog (8 sensors, each up to ~50 ms of
     * transfers and polls); NULL where there is no watchdog. */
    void (*feed_watchdog)(void *ctx);
} rnb_tof_hw_t;

/* One sector's latest measurement. */
typedef struct {
    uint8_t seen;          /* vl6180x_seen_t; VL6180X_SEEN_FAULT also when the sensor is out */
    uint8_t range_mm;      /* valid when seen == VL6180X_SEEN_TARGET */
    uint16_t return_rate;  /* Mcps, 9.7 fixed point */
} rnb_tof_sample_t;

typedef enum {
    RNB_TOF_SENSOR_OFF = 0,  /* in shutdown (not found, or taken out of service) */
    RNB_TOF_SENSOR_IDLE = 1,
    RNB_TOF_SENSOR_RANGING = 2
} rnb_tof_sensor_state_t;

typedef struct {
    const rnb_tof_hw_t *hw;
    vl6180x_timing_t timing;
    uint8_t fault_mask;            /* bit k: sensor k is out of service, sector k reads no data */
    uint8_t state[RNB_N_SECTORS];
    uint8_t errors[RNB_N_SECTORS]; /* consecutive failed transactions */
    uint32_t started_us[RNB_N_SECTORS];
    rnb_tof_sample_t sample[RNB_N_SECTORS];
    uint8_t group;                 /* 0: even sectors, 1: odd sectors */
    uint8_t group_active;
    uint32_t group_start_us;
    uint32_t last_poll_us;
    uint32_t cycle_start_us;
    uint32_t cycle_period_us;      /* 0: as fast as the sensors allow */
    uint32_t last_cycle_us;        /* duration of the last full ring refresh */
    uint32_t cycles;               /* full ring refreshes completed */
    uint32_t last_retry_us;
    uint8_t retry_next;
    uint16_t bus_errors;           /* failed transactions, saturating */
} rnb_tof_t;

/* Releases the sensors one by one, addresses and initialises them. Returns the fault mask. */
uint8_t rnb_tof_boot(rnb_tof_t *tof, const rnb_tof_hw_t *hw, const vl6180x_timing_t *timing);

/* Sets the ring refresh rate; 0 or more than the sensors allow means "as fast as possible". */
void rnb_tof_set_rate_hz(rnb_tof_t *tof, uint16_t rate_hz);

/*
 * Advances the schedule; never blocks for more than a few bus transactions. Returns 1 when a
 * full ring refresh has just completed (tof->sample holds all eight sectors), else 0.
 */
int rnb_tof_step(rnb_tof_t *tof);

/* Microseconds from now until rnb_tof_step next has something to do (0: at once): the rest of
 * the ring's period between refreshes, the shortest measurement time after a group started,
 * the poll interval. For a main loop that sleeps until then. */
uint32_t rnb_tof_quiet_us(const rnb_tof_t *tof, uint32_t now);

/* Worst-case duration of one full ring refresh with the current timing (bus time included). */
uint32_t rnb_tof_worst_case_cycle_us(const rnb_tof_t *tof);

#endif /* RNB_TOF_H */
