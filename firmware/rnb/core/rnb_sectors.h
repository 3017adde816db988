/*
 * From raw sensor readings to what the Pi reads: per-sector filtering and classification, the
 * nearest robot and obstacle, and the legacy one-byte-per-sensor window.
 *
 * Filtering (per sector, once per ring refresh): a median of the last median_window raw ranges,
 * "nothing" counting as farther than anything, so one spurious echo or one dropped echo never
 * reaches the output; then a rate limit of max_step_mm per refresh between two valid ranges
 * (sensor noise and multipath make the VL6180X jump by tens of mm). Appearing and disappearing
 * objects are not rate-limited: an obstacle that comes into view must be reported at its range at
 * once, not slewed in from far away.
 *
 * Classification: a sector whose receiver decoded a valid burst from another robot within the
 * last robot_hold_ms is ROBOT (with the time-of-flight range when the sensor sees it, else
 * "beyond range", which the legacy window shows as 128); else a sector whose sensor is out
 * of service is NO_DATA; else OBSTACLE when the filtered range is below max_range_mm; else NONE.
 * The hold bridges lost bursts of a robot that is still there; it does not outlive the robot: a
 * held robot the time-of-flight sensor was ranging and has lost since its last burst has left
 * (the sector is NONE, or NO_DATA), and is a robot again at its next burst, beyond range or
 * ranged. A robot heard beyond range and never ranged since stays held, burst gaps and all.
 *
 * Legacy level, as the KOVAN lab's Kobot ROS package reads it (github cemoke/kobot,
 * range_n_bearing.py and the behaviours on it): 0 = nothing in range, 1..7 growing as the object
 * gets nearer, linear in range: level = 7 - range * 7 / max_range for range < max_range, so
 * touching (range 0) is 7 and the farthest seventh of the reach is 1. +128 for a robot (a robot
 * heard but beyond time-of-flight range is 128: a robot, nothing in range). A sensor out of service
 * (and the window before the first ring refresh) reads 0xFF, a byte that package refuses: it logs
 * a response error and its fallback walks the level up, so a dead sensor looks like something
 * nearing, never like free space. Register r of the window holds sector (4 - r) mod 8, so that the
 * package's read order [4, 3, 2, 1, 0, 7, 6, 5] yields sectors front first, counter-clockwise.
 */
#ifndef RNB_SECTORS_H
#define RNB_SECTORS_H

#include <stdint.h>

#include "rnb_tof.h"

/* Longest median window the configuration may ask for. */
#define RNB_MEDIAN_MAX 7u
#define RNB_RANGE_NONE 0xFFFFu
/* 255 is never a robot ID: it marks "no robot" in the registers. */
#define RNB_ROBOT_ID_NONE KOBOT_RNB_NO_ROBOT_ID /* protocol/robot.toml */
#define RNB_SECTOR_NONE 0xFFu
#define RNB_LEGACY_ROBOT_FLAG 0x80u
#define RNB_LEGACY_NOTHING 0u      /* nothing in range */
#define RNB_LEGACY_TOUCHING 7u     /* the nearest level; also the number of range levels */
#define RNB_LEGACY_NO_DATA 0xFFu   /* sensor out of service: outside what the package accepts */

typedef enum {
    RNB_CLASS_NONE = 0,
    RNB_CLASS_OBSTACLE = 1,
    RNB_CLASS_ROBOT = 2,
    RNB_CLASS_NO_DATA = 3
} rnb_class_t;

typedef struct {
    uint16_t max_range_mm;   /* ranges at or beyond are "nothing"; also the legacy level scale */
    uint16_t max_step_mm;    /* rate limit between two refreshes */
    uint8_t median_window;   /* 1..RNB_MEDIAN_MAX samples */
    uint32_t robot_hold_ms;  /* a decoded burst keeps its sector ROBOT this long */
} rnb_sectors_config_t;

/* max_range_mm, max_step_mm and median_window come from the configuration block (rnb_app.c);
 * the hold time is the core's own choice. */
/* Three IR frames: one lost burst (collision, deferral) does not flip a robot to obstacle. */
#define RNB_DEFAULT_ROBOT_HOLD_MS 400u

typedef struct {
    uint16_t range_mm;     /* filtered; RNB_RANGE_NONE when nothing in range or no data */
    uint8_t cls;           /* rnb_class_t */
    uint8_t robot_id;      /* RNB_ROBOT_ID_NONE unless cls == ROBOT */
    uint16_t strength;     /* time-of-flight return rate, Mcps 9.7 fixed point; 0 when none */
} rnb_sector_out_t;

typedef struct {
    uint8_t sector;         /* RNB_SECTOR_NONE when there is none */
    uint16_t bearing_cdeg;  /* counter-clockwise from the front, 0..35999 hundredths of a degree */
    uint16_t range_mm;      /* RNB_RANGE_NONE for a robot heard but beyond time-of-flight range */
    uint8_t robot_id;       /* nearest robot only */
} rnb_nearest_t;

typedef struct {
    rnb_sectors_config_t cfg;
    uint16_t history[RNB_N_SECTORS][RNB_MEDIAN_MAX];
    uint8_t n_history[RNB_N_SECTORS];
    uint16_t filtered[RNB_N_SECTORS];
    uint8_t heard_id[RNB_N_SECTORS];
    uint8_t heard_valid[RNB_N_SECTORS];
    uint32_t heard_ms[RNB_N_SECTORS];
    uint8_t ranged_since_heard[RNB_N_SECTORS]; /* the ToF saw the heard robot after its burst */
    rnb_sector_out_t out[RNB_N_SECTORS];
    rnb_nearest_t nearest_robot;
    rnb_nearest_t nearest_obstacle;
} rnb_sectors_t;

void rnb_sectors_init(rnb_sectors_t *s, const rnb_sectors_config_t *cfg);

/* New settings (from the configuration block); a changed median window restarts the filters. */
void rnb_sectors_configure(rnb_sectors_t *s, const rnb_sectors_config_t *cfg);

/* A receiver decoded a burst from robot id in sector k. Own ID and 255 are ignored. */
void rnb_sectors_heard(rnb_sectors_t *s, uint8_t k, uint8_t id, uint8_t own_id, uint32_t now_ms);

/* One full ring refresh: filters, classifies, finds the nearest robot and obstacle. */
void rnb_sectors_update(rnb_sectors_t *s, const rnb_tof_sample_t samples[RNB_N_SECTORS],
                        uint32_t now_ms);

/* Legacy byte of one sector (level 0..7, 7 nearest, +128 for a robot; RNB_LEGACY_NO_DATA). */
uint8_t rnb_legacy_byte(const rnb_sector_out_t *o, uint16_t max_range_mm);

/* The eight legacy registers 0x00..0x07 in register order. */
void rnb_legacy_window(const rnb_sectors_t *s, uint8_t window[RNB_N_SECTORS]);

/* Sector shown in legacy register r. */
uint8_t rnb_legacy_sector_of_register(uint8_t r);

#endif /* RNB_SECTORS_H */
