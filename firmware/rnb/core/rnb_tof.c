#include "rnb_tof.h"

#include <string.h>

/* One byte plus ACK at 400 kHz, for the bus-time budget. */
#define RNB_TOF_BYTE_NS 22500u
/* Bytes on the wire (address bytes included) of the transactions of one measurement. */
#define RNB_TOF_START_BYTES 4u  /* addr+W, index hi, index lo, value */
#define RNB_TOF_POLL_BYTES 7u   /* addr+W, 2 index, addr+R, 3 status bytes */
#define RNB_TOF_RESULT_BYTES 10u
#define RNB_TOF_CLEAR_BYTES 4u
#define RNB_TOF_GROUP_SIZE 4u

static uint8_t sensor_address(uint8_t sensor)
{
    return (uint8_t)(RNB_TOF_BASE_ADDRESS + sensor);
}

static void mark_no_data(rnb_tof_t *tof, uint8_t k)
{
    tof->sample[k].seen = VL6180X_SEEN_FAULT;
    tof->sample[k].range_mm = 0;
    tof->sample[k].return_rate = 0;
}

static void take_out_of_service(rnb_tof_t *tof, uint8_t k)
{
    tof->hw->set_enable(tof->hw->ctx, k, 0);
    tof->state[k] = RNB_TOF_SENSOR_OFF;
    tof->fault_mask |= (uint8_t)(1u << k);
    mark_no_data(tof, k);
}

static void count_bus_error(rnb_tof_t *tof, uint8_t k)
{
    if (tof->bus_errors < 0xFFFFu)
        tof->bus_errors++;
    if (++tof->errors[k] >= RNB_TOF_MAX_ERRORS)
        take_out_of_service(tof, k);
}

/* Wakes sensor k alone (all others are at their own addresses or in shutdown) and addresses it. */
static int bring_up(rnb_tof_t *tof, uint8_t k)
{
    const rnb_tof_hw_t *hw = tof->hw;
    hw->set_enable(hw->ctx, k, 1);
    int rc = VL6180X_ERR_NACK;
    for (uint8_t attempt = 0; attempt < RNB_TOF_BOOT_TRIES && rc != VL6180X_OK; attempt++) {
        hw->delay_us(hw->ctx, RNB_TOF_BOOT_US);
        rc = vl6180x_probe(&hw->bus, VL6180X_DEFAULT_ADDRESS);
    }
    if (rc == VL6180X_OK)
        rc = vl6180x_set_address(&hw->bus, VL6180X_DEFAULT_ADDRESS, sensor_address(k));
    if (rc == VL6180X_OK)
        rc = vl6180x_init(&hw->bus, sensor_address(k), &tof->timing);
    if (rc != VL6180X_OK) {
        take_out_of_service(tof, k);
        return rc;
    }
    tof->fault_mask &= (uint8_t)~(1u << k);
    tof->state[k] = RNB_TOF_SENSOR_IDLE;
    tof->errors[k] = 0;
    return VL6180X_OK;
}

uint8_t rnb_tof_boot(rnb_tof_t *tof, const rnb_tof_hw_t *hw, const vl6180x_timing_t *timing)
{
    memset(tof, 0, sizeof *tof);
    tof->hw = hw;
    tof->timing = *timing;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        hw->set_enable(hw->ctx, k, 0);
        mark_no_data(tof, k);
    }
    /* Shutdown must last long enough for every sensor to really reset (and forget its address). */
    hw->delay_us(hw->ctx, RNB_TOF_BOOT_US);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        (void)bring_up(tof, k);
        if (hw->feed_watchdog)
            hw->feed_watchdog(hw->ctx); /* one sensor done: bounded progress */
    }
    uint32_t now = hw->now_us(hw->ctx);
    tof->cycle_start_us = now;
    tof->last_retry_us = now;
    return tof->fault_mask;
}

void rnb_tof_set_rate_hz(rnb_tof_t *tof, uint16_t rate_hz)
{
    tof->cycle_period_us = rate_hz ? 1000000u / rate_hz : 0u;
}

static uint32_t bytes_us(uint32_t n_bytes)
{
    return (n_bytes * RNB_TOF_BYTE_NS + 999u) / 1000u;
}

uint32_t rnb_tof_worst_case_cycle_us(const rnb_tof_t *tof)
{
    uint32_t poll_round = bytes_us(RNB_TOF_GROUP_SIZE * RNB_TOF_POLL_BYTES);
    uint32_t group = bytes_us(RNB_TOF_GROUP_SIZE * RNB_TOF_START_BYTES) +
                     vl6180x_worst_case_measurement_us(&tof->timing) +
                     /* the last poll before completion misses it by up to one interval */
                     RNB_TOF_POLL_INTERVAL_US + 2u * poll_round +
                     bytes_us(RNB_TOF_GROUP_SIZE * (RNB_TOF_RESULT_BYTES + RNB_TOF_CLEAR_BYTES));
    return 2u * group;
}

static void start_group(rnb_tof_t *tof, uint32_t now)
{
    const rnb_tof_hw_t *hw = tof->hw;
    for (uint8_t k = tof->group; k < RNB_N_SECTORS; k += 2) {
        if (tof->state[k] != RNB_TOF_SENSOR_IDLE)
            continue;
        if (vl6180x_start_range(&hw->bus, sensor_address(k)) == VL6180X_OK) {
            tof->state[k] = RNB_TOF_SENSOR_RANGING;
            tof->started_us[k] = hw->now_us(hw->ctx);
        } else {
            count_bus_error(tof, k);
            if (tof->state[k] != RNB_TOF_SENSOR_OFF)
                mark_no_data(tof, k);
        }
    }
    tof->group_active = 1;
    tof->group_start_us = now;
    tof->last_poll_us = now;
}

/* Polls the running sensors of the active group; returns 1 when none is running any more. */
static int poll_group(rnb_tof_t *tof)
{
    const rnb_tof_hw_t *hw = tof->hw;
    uint32_t timeout = vl6180x_worst_case_measurement_us(&tof->timing) + RNB_TOF_TIMEOUT_MARGIN_US;
    int running = 0;
    for (uint8_t k = tof->group; k < RNB_N_SECTORS; k += 2) {
        if (tof->state[k] != RNB_TOF_SENSOR_RANGING)
            continue;
        vl6180x_range_t r;
        int rc = vl6180x_poll_range(&hw->bus, sensor_address(k), &r);
        uint32_t now = hw->now_us(hw->ctx);
        if (rc == 1) {
            tof->state[k] = RNB_TOF_SENSOR_IDLE;
            tof->sample[k].seen = r.seen;
            tof->sample[k].range_mm = r.range_mm;
            tof->sample[k].return_rate = r.return_rate;
            if (r.seen == VL6180X_SEEN_FAULT)
                count_bus_error(tof, k);
            else
                tof->errors[k] = 0;
        } else if (rc == 0 && now - tof->started_us[k] <= timeout) {
            running = 1;
        } else {
            /* A NACK, or a measurement that never ends: this sector has no data this cycle. */
            tof->state[k] = RNB_TOF_SENSOR_IDLE;
            count_bus_error(tof, k);
            if (tof->state[k] != RNB_TOF_SENSOR_OFF)
                mark_no_data(tof, k);
        }
    }
    return !running;
}

static void retry_faulted(rnb_tof_t *tof, uint32_t now)
{
    if (!tof->fault_mask || now - tof->last_retry_us < RNB_TOF_RETRY_US)
        return;
    tof->last_retry_us = now;
    for (uint8_t i = 0; i < RNB_N_SECTORS; i++) {
        uint8_t k = (uint8_t)((tof->retry_next + i) % RNB_N_SECTORS);
        if (tof->fault_mask & (1u << k)) {
            tof->retry_next = (uint8_t)((k + 1u) % RNB_N_SECTORS);
            (void)bring_up(tof, k);
            return;
        }
    }
}

int rnb_tof_step(rnb_tof_t *tof)
{
    uint32_t now = tof->hw->now_us(tof->hw->ctx);
    if (!tof->group_active) {
        if (tof->group == 0) {
            if (now - tof->cycle_start_us < tof->cycle_period_us)
                return 0;
            /* Retries happen between cycles, when no sensor is ranging. */
            retry_faulted(tof, now);
            now = tof->hw->now_us(tof->hw->ctx);
            tof->cycle_start_us = now;
        }
        start_group(tof, now);
        return 0;
    }
    if (now - tof->group_start_us < vl6180x_min_measurement_us(&tof->timing) ||
        now - tof->last_poll_us < RNB_TOF_POLL_INTERVAL_US)
        return 0;
    tof->last_poll_us = now;
    if (!poll_group(tof))
        return 0;
    tof->group_active = 0;
    if (tof->group == 0) {
        tof->group = 1;
        start_group(tof, tof->hw->now_us(tof->hw->ctx));
        return 0;
    }
    tof->group = 0;
    tof->cycles++;
    tof->last_cycle_us = tof->hw->now_us(tof->hw->ctx) - tof->cycle_start_us;
    return 1;
}

static uint32_t left_of(uint32_t elapsed, uint32_t wait)
{
    return elapsed < wait ? wait - elapsed : 0u;
}

uint32_t rnb_tof_quiet_us(const rnb_tof_t *tof, uint32_t now)
{
    if (!tof->group_active) /* group 1 starts at once after group 0 */
        return tof->group == 0 ? left_of(now - tof->cycle_start_us, tof->cycle_period_us) : 0u;
    /* rnb_tof_step polls once both waits are over */
    uint32_t measuring = left_of(now - tof->group_start_us, vl6180x_min_measurement_us(&tof->timing));
    uint32_t interval = left_of(now - tof->last_poll_us, RNB_TOF_POLL_INTERVAL_US);
    return measuring > interval ? measuring : interval;
}
