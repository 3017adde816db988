#include "rnb_sectors.h"

#include <string.h>

#define SECTOR_CDEG (36000u / RNB_N_SECTORS)

static rnb_sectors_config_t sanitised(const rnb_sectors_config_t *cfg)
{
    rnb_sectors_config_t c = *cfg;
    if (c.median_window < 1u)
        c.median_window = 1u;
    if (c.median_window > RNB_MEDIAN_MAX)
        c.median_window = RNB_MEDIAN_MAX;
    if (c.max_range_mm == 0u)
        c.max_range_mm = 1u;
    return c;
}

void rnb_sectors_init(rnb_sectors_t *s, const rnb_sectors_config_t *cfg)
{
    memset(s, 0, sizeof *s);
    s->cfg = sanitised(cfg);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        s->filtered[k] = RNB_RANGE_NONE;
        s->out[k] = (rnb_sector_out_t){RNB_RANGE_NONE, RNB_CLASS_NO_DATA, RNB_ROBOT_ID_NONE, 0};
    }
    s->nearest_robot = (rnb_nearest_t){RNB_SECTOR_NONE, 0, RNB_RANGE_NONE, RNB_ROBOT_ID_NONE};
    s->nearest_obstacle = s->nearest_robot;
}

void rnb_sectors_configure(rnb_sectors_t *s, const rnb_sectors_config_t *cfg)
{
    rnb_sectors_config_t c = sanitised(cfg);
    if (c.median_window != s->cfg.median_window)
        memset(s->n_history, 0, sizeof s->n_history);
    s->cfg = c;
}

void rnb_sectors_heard(rnb_sectors_t *s, uint8_t k, uint8_t id, uint8_t own_id, uint32_t now_ms)
{
    /* Our own ID can only be our own burst reflected by an obstacle. */
    if (k >= RNB_N_SECTORS || id == own_id || id == RNB_ROBOT_ID_NONE)
        return;
    s->heard_id[k] = id;
    s->heard_valid[k] = 1;
    s->heard_ms[k] = now_ms;
    s->ranged_since_heard[k] = 0;
}

static uint16_t raw_range(const rnb_tof_sample_t *t, uint16_t max_range_mm)
{
    switch (t->seen) {
    case VL6180X_SEEN_TARGET:
        return t->range_mm < max_range_mm ? t->range_mm : RNB_RANGE_NONE;
    case VL6180X_SEEN_TOUCHING:
        return 0;
    default:
        return RNB_RANGE_NONE;
    }
}

static uint16_t median(const uint16_t *v, uint8_t n)
{
    uint16_t sorted[RNB_MEDIAN_MAX];
    for (uint8_t i = 0; i < n; i++) {
        uint8_t j = i;
        while (j > 0 && sorted[j - 1] > v[i]) {
            sorted[j] = sorted[j - 1];
            j--;
        }
        sorted[j] = v[i];
    }
    /* For an even count (start-up) the upper middle: errs towards "farther", never invents. */
    return sorted[n / 2];
}

static uint16_t filter_range(rnb_sectors_t *s, uint8_t k, uint16_t raw)
{
    uint16_t *h = s->history[k];
    if (s->n_history[k] < s->cfg.median_window)
        s->n_history[k]++;
    memmove(h + 1, h, (RNB_MEDIAN_MAX - 1u) * sizeof h[0]);
    h[0] = raw;
    uint16_t m = median(h, s->n_history[k]);
    uint16_t prev = s->filtered[k];
    if (m != RNB_RANGE_NONE && prev != RNB_RANGE_NONE) {
        uint16_t step = s->cfg.max_step_mm;
        if (m > prev + step)
            m = (uint16_t)(prev + step);
        else if (prev > step && m < prev - step)
            m = (uint16_t)(prev - step);
    }
    s->filtered[k] = m;
    return m;
}

static uint16_t bearing_of(uint8_t k)
{
    return (uint16_t)(k * SECTOR_CDEG);
}

/* A robot heard in two neighbouring sectors is most likely on the boundary between them. */
static uint16_t robot_bearing(const rnb_sectors_t *s, uint8_t k)
{
    uint8_t id = s->out[k].robot_id;
    uint8_t left = (uint8_t)((k + 1u) % RNB_N_SECTORS);
    uint8_t right = (uint8_t)((k + RNB_N_SECTORS - 1u) % RNB_N_SECTORS);
    int has_left = s->out[left].cls == RNB_CLASS_ROBOT && s->out[left].robot_id == id;
    int has_right = s->out[right].cls == RNB_CLASS_ROBOT && s->out[right].robot_id == id;
    uint32_t b = bearing_of(k);
    if (has_left && !has_right)
        b += SECTOR_CDEG / 2u;
    else if (has_right && !has_left)
        b = (b + 36000u - SECTOR_CDEG / 2u) % 36000u;
    return (uint16_t)b;
}

void rnb_sectors_update(rnb_sectors_t *s, const rnb_tof_sample_t samples[RNB_N_SECTORS],
                        uint32_t now_ms)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        rnb_sector_out_t *o = &s->out[k];
        int no_data = samples[k].seen == VL6180X_SEEN_FAULT;
        uint16_t range = RNB_RANGE_NONE;
        if (no_data) {
            /* Stale history must not come back when the sensor does. */
            s->n_history[k] = 0;
            s->filtered[k] = RNB_RANGE_NONE;
        } else {
            range = filter_range(s, k, raw_range(&samples[k], s->cfg.max_range_mm));
        }
        if (s->heard_valid[k] && now_ms - s->heard_ms[k] > s->cfg.robot_hold_ms)
            s->heard_valid[k] = 0;
        /* Held, ranged after its last burst, and out of the sensor's sight now: the robot has
         * left. The hold stays armed, so it is a robot again if the sensor finds it once more
         * within the hold time (a dropout longer than the median rides out), not an obstacle. */
        int robot_left = 0;
        if (s->heard_valid[k]) {
            if (range != RNB_RANGE_NONE)
                s->ranged_since_heard[k] = 1;
            else
                robot_left = s->ranged_since_heard[k];
        }
        o->range_mm = range;
        o->strength = (!no_data && range != RNB_RANGE_NONE) ? samples[k].return_rate : 0;
        o->robot_id = RNB_ROBOT_ID_NONE;
        if (s->heard_valid[k] && !robot_left) {
            o->cls = RNB_CLASS_ROBOT;
            o->robot_id = s->heard_id[k];
        } else if (no_data) {
            o->cls = RNB_CLASS_NO_DATA;
        } else {
            o->cls = range != RNB_RANGE_NONE ? RNB_CLASS_OBSTACLE : RNB_CLASS_NONE;
        }
    }
    rnb_nearest_t none = {RNB_SECTOR_NONE, 0, RNB_RANGE_NONE, RNB_ROBOT_ID_NONE};
    s->nearest_robot = none;
    s->nearest_obstacle = none;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        const rnb_sector_out_t *o = &s->out[k];
        if (o->cls == RNB_CLASS_ROBOT &&
            (s->nearest_robot.sector == RNB_SECTOR_NONE || o->range_mm < s->nearest_robot.range_mm)) {
            s->nearest_robot = (rnb_nearest_t){k, robot_bearing(s, k), o->range_mm, o->robot_id};
        } else if (o->cls == RNB_CLASS_OBSTACLE && o->range_mm < s->nearest_obstacle.range_mm) {
            s->nearest_obstacle = (rnb_nearest_t){k, bearing_of(k), o->range_mm, RNB_ROBOT_ID_NONE};
        }
    }
}

uint8_t rnb_legacy_byte(const rnb_sector_out_t *o, uint16_t max_range_mm)
{
    if (o->cls == RNB_CLASS_NO_DATA)
        return RNB_LEGACY_NO_DATA;
    uint8_t level = RNB_LEGACY_NOTHING;
    if (max_range_mm > 0u && o->range_mm != RNB_RANGE_NONE && o->range_mm < max_range_mm)
        level = (uint8_t)(RNB_LEGACY_TOUCHING -
                          (uint32_t)o->range_mm * RNB_LEGACY_TOUCHING / max_range_mm);
    return (uint8_t)(level | (o->cls == RNB_CLASS_ROBOT ? RNB_LEGACY_ROBOT_FLAG : 0u));
}

uint8_t rnb_legacy_sector_of_register(uint8_t r)
{
    return (uint8_t)((4u + RNB_N_SECTORS - (r % RNB_N_SECTORS)) % RNB_N_SECTORS);
}

void rnb_legacy_window(const rnb_sectors_t *s, uint8_t window[RNB_N_SECTORS])
{
    for (uint8_t r = 0; r < RNB_N_SECTORS; r++)
        window[r] = rnb_legacy_byte(&s->out[rnb_legacy_sector_of_register(r)], s->cfg.max_range_mm);
}
