#include "rnb_app.h"

#include <stddef.h>
#include <string.h>

_Static_assert((int)RNB_CLASS_NONE == (int)RNB_SECTOR_CLASS_NONE &&
                   (int)RNB_CLASS_OBSTACLE == (int)RNB_SECTOR_CLASS_OBSTACLE &&
                   (int)RNB_CLASS_ROBOT == (int)RNB_SECTOR_CLASS_ROBOT &&
                   (int)RNB_CLASS_NO_DATA == (int)RNB_SECTOR_CLASS_NO_DATA,
               "the core's classes are the map's enum values");
_Static_assert(RNB_REG_LEGACY_LEVEL_COUNT == RNB_N_SECTORS && RNB_REG_RANGE_COUNT == RNB_N_SECTORS,
               "one legacy byte and one range per sector");
_Static_assert(RNB_REG_ROBOT_ID_MAX < RNB_ROBOT_ID_NONE, "255 stays free to mean no robot");

/* signal register: return rate (Mcps, 9.7 fixed point) >> 5 = 1/4 Mcps per count, saturating
 * at 64 Mcps (a white target at about 40 mm; about 10 Mcps at 100 mm). */
#define SIGNAL_SHIFT 5u

/* A millisecond clock that runs on through the wrap of the 32-bit microsecond clock. */
static uint32_t app_ms(rnb_app_t *app, uint32_t now_us)
{
    app->us_remainder += now_us - app->last_us;
    app->last_us = now_us;
    app->now_ms += app->us_remainder / 1000u;
    app->us_remainder %= 1000u;
    return app->now_ms;
}

static rnb_sectors_config_t sectors_config(const rnb_config_t *c)
{
    return (rnb_sectors_config_t){c->max_range, c->max_range_step, c->median_window,
                                  RNB_DEFAULT_ROBOT_HOLD_MS};
}

static void read_config(const rnb_app_t *app, rnb_config_t *c)
{
    kobot_regfile_device_read(&app->rf, RNB_BLOCK_CONFIG_OFFSET, c, sizeof *c);
}

static void on_apply(void *ctx, const kobot_block_desc_t *block, const uint8_t *data)
{
    rnb_app_t *app = ctx;
    if (block->offset == RNB_BLOCK_IR_OUTBOX_OFFSET) {
        /* The ID as configured now, even if the scan that applies it has not come yet: the
         * sender's MAC covers the ID it just configured. */
        uint8_t id = app->own_id;
        kobot_regfile_device_read(&app->rf, RNB_REG_ROBOT_ID, &id, 1);
        rnb_link_outbox(&app->link, data, id);
    }
    else if (block->offset == RNB_BLOCK_COMMAND_OFFSET)
        rnb_link_consume(&app->link, data[RNB_REG_IR_RX_CONSUME - RNB_BLOCK_COMMAND_OFFSET]);
}

void rnb_app_seed(rnb_app_t *app, uint32_t seed)
{
    app->link.tx.rng = seed ? seed : 1u;
}

void rnb_app_init(rnb_app_t *app, rnb_tof_t *tof, uint8_t reset_cause, uint32_t now_us)
{
    memset(app, 0, sizeof *app);
    kobot_regfile_init(&app->rf, &RNB_MAP, app->storage, RNB_STATUS_STICKY_MASK);
    app->rf.on_apply = on_apply;
    app->rf.ctx = app;
    app->tof = tof;
    app->last_us = now_us;
    const uint8_t fw[4] = {RNB_FW_MAJOR, RNB_FW_MINOR, RNB_FW_PATCH, RNB_HW_REV};
    kobot_regfile_device_write(&app->rf, RNB_REG_FW_MAJOR, fw, sizeof fw);
    kobot_regfile_device_write(&app->rf, RNB_REG_RESET_CAUSE, &reset_cause, 1);
    if (reset_cause == RNB_RESET_CAUSE_WATCHDOG)
        kobot_regfile_set_status(&app->rf, RNB_STATUS_WATCHDOG_RESET, true);
    if (reset_cause == RNB_RESET_CAUSE_BROWN_OUT)
        kobot_regfile_set_status(&app->rf, RNB_STATUS_BROWN_OUT, true);
    read_config(app, &app->applied);
    rnb_sectors_config_t sc = sectors_config(&app->applied);
    rnb_sectors_init(&app->sectors, &sc);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        rnb_ir_rx_init(&app->rx[k]);
    app->own_id = app->applied.robot_id;
    rnb_ir_tx_init(&app->tx, app->own_id, now_us);
    rnb_link_init(&app->link, 0x2545F491u ^ now_us, now_us);
    app->emitter_enable = 1;
    if (tof)
        rnb_tof_set_rate_hz(tof, app->applied.sample_rate);
    /* The identity is readable from the first transaction, before the first scan (as on the
     * LLC): a master identifying the board at power-up must not see firmware 0.0.0. */
    kobot_regfile_publish_now(&app->rf);
}

void rnb_app_ir_edge(rnb_app_t *app, uint8_t sector, uint32_t t_us, uint8_t mark)
{
    if (sector >= RNB_N_SECTORS)
        return;
    rnb_ir_rx_edge(&app->rx[sector], t_us, mark);
    rnb_link_edge(&app->link, sector, t_us, mark);
}

static void blank_id_decoders(rnb_app_t *app, uint32_t until_us)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        rnb_ir_rx_blank(&app->rx[k], until_us);
}

/* now_us is before until_us + the blanking guard (and not more than a second before: the
 * test stays right through the 32-bit clock's wrap, where a signed difference flips after
 * 35.8 minutes). */
static int before_guard_end(uint32_t now_us, uint32_t until_us)
{
    uint32_t left = until_us + RNB_IR_BLANK_GUARD_US - now_us;
    return left != 0u && left <= RNB_IR_BLANK_GUARD_US + 1000000u;
}

/* The data link's step: its frames' results, then its sender. */
static int data_link_poll(rnb_app_t *app, uint32_t now_us, int id_busy)
{
    rnb_link_t *l = &app->link;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        int sender = rnb_link_poll_rx(l, k, now_us, app->own_id);
        if (sender >= 0)
            rnb_sectors_heard(&app->sectors, k, (uint8_t)sender, app->own_id, app_ms(app, now_us));
    }
    /* The emitter finishes a burst within a unit T of its nominal end: a guard keeps a data
     * frame from being refused by a still-playing emitter. */
    int id_on_air = before_guard_end(now_us, app->burst_until_us);
    switch (rnb_link_poll_tx(l, now_us, id_busy, id_on_air, app->emitter_enable)) {
    case RNB_LINK_START:
        blank_id_decoders(app, l->tx.on_air_until_us + RNB_IR_BLANK_GUARD_US);
        return RNB_APP_IR_DATA;
    case RNB_LINK_ABORT:
        blank_id_decoders(app, now_us + RNB_IR_BLANK_GUARD_US);
        return RNB_APP_IR_ABORT;
    default:
        return RNB_APP_IR_NONE;
    }
}

static int start_burst(rnb_app_t *app, uint32_t now_us);

int rnb_app_ir_poll(rnb_app_t *app, uint32_t now_us)
{
    int busy = 0;
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        int id = rnb_ir_rx_poll(&app->rx[k], now_us);
        if (id >= 0)
            rnb_sectors_heard(&app->sectors, k, (uint8_t)id, app->own_id, app_ms(app, now_us));
        busy |= rnb_ir_rx_busy(&app->rx[k]);
    }
    int data = data_link_poll(app, now_us, busy);
    if (data != RNB_APP_IR_NONE)
        return data;
    app->tx.enabled = app->emitter_enable;
    if (app->link.jam_owed) {
        /* a data frame broke at a receiver here (noise, or two senders): its sender may still
         * be on air; the own ID burst now, off schedule, makes it sense a collision and retry
         * (frames are not acknowledged: a receiver that stays silent loses the frame) */
        app->link.jam_owed = 0;
        if (app->emitter_enable && !rnb_link_on_air(&app->link) &&
            !before_guard_end(now_us, app->burst_until_us))
            return start_burst(app, now_us);
    }
    /* Own data frame on air: the ID schedule sees a busy channel and skips its slot. */
    /* ... and the same guard after a data frame, own or aborted, before an ID burst */
    int data_recent = before_guard_end(now_us, app->link.tx.on_air_until_us);
    /* ... and the data path's listen-before-talk silence: a mark on any receiver in the last
     * 8 T, though no decoder took it (the rest of a frame that noise broke here) */
    int marks_recent = now_us - app->link.last_activity_us < RNB_IRD_LBT_IDLE_US;
    busy |= rnb_link_rx_busy(&app->link) || rnb_link_on_air(&app->link) || data_recent ||
            marks_recent;
    if (!rnb_ir_tx_poll(&app->tx, now_us, busy))
        return RNB_APP_IR_NONE;
    return start_burst(app, now_us);
}

/* The own ID burst from now: encoded, its end kept, the own decoders blanked through it. */
static int start_burst(rnb_app_t *app, uint32_t now_us)
{
    rnb_link_id_sent(&app->link);
    app->burst_len = rnb_ir_encode(app->own_id, app->burst_us);
    uint32_t length = 0;
    for (uint8_t i = 0; i < app->burst_len; i++)
        length += app->burst_us[i];
    app->burst_until_us = now_us + length;
    blank_id_decoders(app, now_us + length + RNB_IR_BLANK_GUARD_US);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        rnb_ird_rx_blank(&app->link.rx[k], now_us + length + RNB_IR_BLANK_GUARD_US);
    return RNB_APP_IR_BURST;
}

uint32_t rnb_app_ir_quiet_us(const rnb_app_t *app, uint32_t now_us)
{
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        if (rnb_ir_rx_busy(&app->rx[k]) || app->rx[k].pending_id >= 0)
            return 0;
        if (rnb_ird_rx_busy(&app->link.rx[k]) || app->link.rx[k].result != RNB_IRD_NONE)
            return 0;
    }
    const rnb_ird_tx_t *dtx = &app->link.tx;
    if (dtx->n_queued || dtx->state != RNB_IRD_TX_IDLE)
        return 0;
    if (before_guard_end(now_us, dtx->on_air_until_us) || before_guard_end(now_us, app->burst_until_us))
        return 0;
    if (!app->emitter_enable)
        return UINT32_MAX;
    return rnb_ir_tx_quiet_us(&app->tx, now_us);
}

uint32_t rnb_app_quiet_us(const rnb_app_t *app, uint32_t now_us)
{
    uint32_t quiet = rnb_app_ir_quiet_us(app, now_us);
    if (app->tof) {
        uint32_t ring = rnb_tof_quiet_us(app->tof, now_us);
        if (ring < quiet)
            quiet = ring;
    }
    return quiet;
}

const uint8_t *rnb_app_data_frame(const rnb_app_t *app, uint8_t *len)
{
    *len = app->link.tx.queue[0].len;
    return app->link.tx.queue[0].bytes;
}

int16_t rnb_bearing_mrad(uint16_t bearing_cdeg)
{
    int32_t cdeg = bearing_cdeg % 36000u;
    if (cdeg >= 18000)
        cdeg -= 36000;
    /* pi / 18000 rad = 0.17453 mrad per hundredth of a degree, rounded half away from zero */
    int32_t num = cdeg * 17453;
    return (int16_t)((num + (num >= 0 ? 50000 : -50000)) / 100000);
}

/* 0 on the wire is "no range measured" (nothing, no data, a robot heard beyond range), so it
 * must never also mean "touching": an object at the sensor face (range 0, or an underflow) reads
 * as the smallest range, 1 mm. */
static uint16_t range_register(uint16_t range_mm)
{
    if (range_mm == RNB_RANGE_NONE)
        return KOBOT_RNB_RANGE_UNMEASURED_MM;
    return range_mm < KOBOT_RNB_RANGE_NEAREST_MM ? KOBOT_RNB_RANGE_NEAREST_MM : range_mm;
}

void rnb_app_scan_done(rnb_app_t *app, uint32_t now_us)
{
    uint32_t now_ms = app_ms(app, now_us);
    rnb_tof_sample_t none[RNB_N_SECTORS];
    const rnb_tof_sample_t *samples = none;
    uint8_t sensor_ok = 0xFFu;
    if (app->tof) {
        samples = app->tof->sample;
        sensor_ok = (uint8_t)~app->tof->fault_mask;
    } else {
        for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
            none[k] = (rnb_tof_sample_t){VL6180X_SEEN_NOTHING, 0, 0};
    }
    rnb_sectors_update(&app->sectors, samples, now_ms);
    const rnb_sectors_t *s = &app->sectors;

    rnb_telemetry_t t;
    memset(&t, 0, sizeof t);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++) {
        const rnb_sector_out_t *o = &s->out[k];
        t.range[k] = range_register(o->range_mm);
        t.sector_class[k] = o->cls;
        uint32_t sig = (uint32_t)o->strength >> SIGNAL_SHIFT;
        t.signal[k] = (uint8_t)(sig > 255u ? 255u : sig);
        t.robot_id_seen[k] = o->robot_id;
    }
    t.nearest_robot_id = s->nearest_robot.robot_id;
    if (s->nearest_robot.sector != RNB_SECTOR_NONE) {
        t.nearest_robot_range = range_register(s->nearest_robot.range_mm);
        t.nearest_robot_bearing = rnb_bearing_mrad(s->nearest_robot.bearing_cdeg);
    }
    if (s->nearest_obstacle.sector != RNB_SECTOR_NONE) {
        t.nearest_obstacle_range = range_register(s->nearest_obstacle.range_mm);
        t.nearest_obstacle_bearing = rnb_bearing_mrad(s->nearest_obstacle.bearing_cdeg);
    }
    t.sensor_ok = sensor_ok;
    t.uptime = app->uptime_ms;

    kobot_regfile_t *rf = &app->rf;
    kobot_regfile_device_write(rf, RNB_REG_UPTIME, &t.uptime, sizeof t.uptime);
    kobot_regfile_device_write(rf, RNB_REG_SENSOR_OK, &t.sensor_ok, 1);
    /* range .. telemetry_reserved2: everything of the scan after the status word */
    kobot_regfile_device_write(rf, RNB_REG_RANGE, (const uint8_t *)&t + offsetof(rnb_telemetry_t, range),
                               RNB_REG_TELEMETRY_CRC - RNB_REG_RANGE);
    uint8_t window[RNB_N_SECTORS];
    rnb_legacy_window(s, window);
    kobot_regfile_device_write(rf, RNB_REG_LEGACY_LEVEL, window, sizeof window);
    if (app->tof) {
        uint16_t e = app->tof->bus_errors;
        kobot_regfile_device_write(rf, RNB_REG_ERR_SENSOR, &e, 2);
    }
}

static void apply_config(rnb_app_t *app)
{
    rnb_config_t c;
    read_config(app, &c);
    if (memcmp(&c, &app->applied, sizeof c) == 0)
        return;
    rnb_sectors_config_t sc = sectors_config(&c);
    rnb_sectors_configure(&app->sectors, &sc);
    if (app->tof)
        rnb_tof_set_rate_hz(app->tof, c.sample_rate);
    app->own_id = c.robot_id;
    app->tx.id = c.robot_id;
    /* Robots of one seed (or boards booted alike) draw different back-offs. */
    rnb_app_seed(app, app->link.tx.rng ^ ((uint32_t)c.robot_id * 0x9E3779B1u));
    /* A robot heard with what is now our own ID would read as ourselves: forget it. */
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        if (app->sectors.heard_id[k] == c.robot_id)
            app->sectors.heard_valid[k] = 0;
    app->applied = c;
}

/* The link's inbox, counters and flags into the working image. */
static void publish_link(rnb_app_t *app)
{
    kobot_regfile_t *rf = &app->rf;
    rnb_link_t *l = &app->link;
    uint8_t inbox[RNB_BLOCK_IR_INBOX_SIZE - 2u];
    rnb_link_inbox_bytes(l, inbox);
    kobot_regfile_device_write(rf, RNB_BLOCK_IR_INBOX_OFFSET, inbox, sizeof inbox);
    const uint16_t counters[3] = {l->err_crc, l->err_collision, l->err_dropped};
    kobot_regfile_device_write(rf, RNB_REG_ERR_IR_CRC, counters, sizeof counters);
    kobot_regfile_set_status(rf, RNB_STATUS_IR_RECEIVED, l->n_inbox != 0u);
    kobot_regfile_set_status(rf, RNB_STATUS_IR_TX_BUSY, l->tx.n_queued != 0u);
    if (l->raised_sent)
        kobot_regfile_set_status(rf, RNB_STATUS_IR_SENT, true);
    if (l->raised_crc)
        kobot_regfile_set_status(rf, RNB_STATUS_IR_CRC_FAILED, true);
    if (l->raised_collided)
        kobot_regfile_set_status(rf, RNB_STATUS_IR_COLLIDED, true);
    l->raised_sent = l->raised_crc = l->raised_collided = 0;
}

void rnb_app_tick(rnb_app_t *app, uint32_t ms)
{
    kobot_regfile_t *rf = &app->rf;
    apply_config(app);
    publish_link(app);
    uint8_t enable = 1;
    kobot_regfile_device_read(rf, RNB_REG_EMITTER_ENABLE, &enable, 1);
    app->emitter_enable = enable ? 1u : 0u;
    kobot_regfile_set_status(rf, RNB_STATUS_EMITTER_OFF, !app->emitter_enable);
    kobot_regfile_set_status(rf, RNB_STATUS_SENSOR_FAULT, app->tof && app->tof->fault_mask);
    app->uptime_ms += ms;
    kobot_regfile_tick(rf, ms);
    /* The heartbeat may just have reset the command block: emission follows at once. */
    kobot_regfile_device_read(rf, RNB_REG_EMITTER_ENABLE, &enable, 1);
    app->emitter_enable = enable ? 1u : 0u;
}

void rnb_app_set_bus_health(rnb_app_t *app, uint32_t bus_errors, uint32_t peripheral_resets)
{
    uint16_t e = (uint16_t)(bus_errors > 0xFFFFu ? 0xFFFFu : bus_errors);
    uint16_t r = (uint16_t)(peripheral_resets > 0xFFFFu ? 0xFFFFu : peripheral_resets);
    kobot_regfile_device_write(&app->rf, RNB_REG_ERR_BUS, &e, 2);
    kobot_regfile_device_write(&app->rf, RNB_REG_ERR_I2C_RESET, &r, 2);
    if (bus_errors != app->last_bus_errors)
        kobot_regfile_set_status(&app->rf, RNB_STATUS_BUS_ERROR, true);
    app->last_bus_errors = bus_errors;
}
