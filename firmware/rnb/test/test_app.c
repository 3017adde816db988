/* The firmware core as the Pi sees it: scans published through the register map. */
#include <stddef.h>
#include <string.h>

#include "kobot_crc.h"
#include "rnb_check.h"
#include "rnb_sim.h"

static rnb_sim_t *const w = &rnb_test_world;

static rnb_telemetry_t read_telemetry(void)
{
    uint8_t raw[RNB_BLOCK_TELEMETRY_SIZE];
    rnb_sim_master_read(w, RNB_BLOCK_TELEMETRY_OFFSET, raw, sizeof raw);
    CHECK(kobot_block_check_ok(RNB_I2C_ADDRESS, RNB_BLOCK_TELEMETRY_OFFSET, raw, sizeof raw));
    rnb_telemetry_t t;
    memcpy(&t, raw, sizeof t);
    return t;
}

static void write_config(uint8_t robot_id, uint16_t max_range_mm, uint8_t rate_hz)
{
    uint8_t cur[RNB_BLOCK_CONFIG_SIZE];
    rnb_sim_master_read(w, RNB_BLOCK_CONFIG_OFFSET, cur, sizeof cur);
    rnb_config_t c;
    memcpy(&c, cur, sizeof c);
    c.robot_id = robot_id;
    c.max_range = max_range_mm;
    c.sample_rate = rate_hz;
    rnb_sim_master_write(w, RNB_BLOCK_CONFIG_OFFSET, (const uint8_t *)&c, sizeof c);
}

static void write_command(uint8_t emitter_enable)
{
    rnb_command_t c = {0, emitter_enable, 0, {0, 0}};
    rnb_sim_master_write(w, RNB_BLOCK_COMMAND_OFFSET, (const uint8_t *)&c, sizeof c);
}

static void every_scan_is_published_as_one_snapshot(void)
{
    rnb_sim_init(w, 0, 11);
    rnb_sim_set_target(w, 0, 1, 100);
    rnb_sim_set_target(w, 6, 1, 45);
    uint32_t scans = rnb_sim_run_us(w, 500000);
    rnb_telemetry_t t = read_telemetry();
    CHECK(scans >= 10);
    CHECK_EQ(t.seq, scans);
    CHECK_EQ(t.range[0], 100);
    CHECK_EQ(t.sector_class[0], RNB_SECTOR_CLASS_OBSTACLE);
    CHECK_EQ(t.range[6], 45);
    CHECK_EQ(t.range[3], 0);
    CHECK_EQ(t.sector_class[3], RNB_SECTOR_CLASS_NONE);
    CHECK(t.signal[6] > t.signal[0]); /* nearer, stronger return */
    CHECK_EQ(t.signal[3], 0);
    CHECK_EQ(t.sensor_ok, 0xFF);
    CHECK_EQ(t.nearest_obstacle_range, 45);
    CHECK_EQ(t.nearest_obstacle_bearing, -1571); /* sector 6 = 270 deg = -pi/2 */
    CHECK_EQ(t.nearest_robot_id, RNB_ROBOT_ID_NONE);
    CHECK_EQ(t.nearest_robot_range, 0);
    CHECK_EQ(t.uptime / 100, 4); /* 500 ms of running, published with the last complete scan */
    /* The legacy window, read byte by byte like the old Pi driver: front first. */
    static const uint8_t pi_order[8] = {4, 3, 2, 1, 0, 7, 6, 5};
    uint8_t level[8];
    for (uint8_t i = 0; i < 8; i++)
        rnb_sim_master_read(w, pi_order[i], &level[i], 1);
    CHECK_EQ(level[0], 7 - 100 * 7 / 200); /* larger is nearer */
    CHECK_EQ(level[6], 7 - 45 * 7 / 200);
    CHECK_EQ(level[3], 0);                 /* nothing in range */
}

static void a_robot_that_sends_its_id_is_told_from_an_obstacle(void)
{
    rnb_sim_init(w, 0, 12);
    write_config(3, 200, 25);
    rnb_sim_set_target(w, 2, 1, 80); /* another robot at 90 degrees */
    rnb_sim_set_target(w, 4, 1, 60); /* a wall behind */
    for (int i = 0; i < 5; i++) {
        rnb_sim_hear(w, 2, 42, 0);
        rnb_sim_run_us(w, 128000);
    }
    rnb_telemetry_t t = read_telemetry();
    CHECK_EQ(t.sector_class[2], RNB_SECTOR_CLASS_ROBOT);
    CHECK_EQ(t.robot_id_seen[2], 42);
    CHECK_EQ(t.range[2], 80);
    CHECK_EQ(t.sector_class[4], RNB_SECTOR_CLASS_OBSTACLE);
    CHECK_EQ(t.robot_id_seen[4], RNB_ROBOT_ID_NONE);
    CHECK_EQ(t.nearest_robot_id, 42);
    CHECK_EQ(t.nearest_robot_range, 80);
    CHECK_EQ(t.nearest_robot_bearing, 1571);
    CHECK_EQ(t.nearest_obstacle_range, 60);
    uint8_t b;
    rnb_sim_master_read(w, 2, &b, 1); /* register 2 holds sector 2 */
    CHECK_EQ(b, 128 + 7 - 80 * 7 / 200);
    /* The robot leaves: after the hold time the sector is plain again. */
    rnb_sim_set_target(w, 2, 0, 0);
    rnb_sim_run_us(w, 600000);
    t = read_telemetry();
    CHECK_EQ(t.sector_class[2], RNB_SECTOR_CLASS_NONE);
    CHECK_EQ(t.nearest_robot_id, RNB_ROBOT_ID_NONE);
}

/* On the wire, range 0 means "no range measured" and nothing else: an object at the sensor
 * face reads 1 mm (the old core published 0, so touching and "a robot heard beyond range" were
 * the same number), and a robot that leaves is not published at range 0 while its hold runs. */
static void range_zero_only_ever_means_no_range_measured(void)
{
    rnb_sim_init(w, 0, 17);
    write_config(3, 200, 25);
    rnb_sim_set_target(w, 1, 1, 0); /* a wall against sector 1's window */
    rnb_sim_set_target(w, 0, 1, 60); /* another robot ahead */
    for (int i = 0; i < 4; i++) {
        rnb_sim_hear(w, 0, 42, 0);
        rnb_sim_run_us(w, 128000);
    }
    rnb_telemetry_t t = read_telemetry();
    CHECK_EQ(t.sector_class[1], RNB_SECTOR_CLASS_OBSTACLE);
    CHECK_EQ(t.range[1], KOBOT_RNB_RANGE_NEAREST_MM);
    CHECK_EQ(t.nearest_obstacle_range, KOBOT_RNB_RANGE_NEAREST_MM);
    uint8_t b;
    rnb_sim_master_read(w, 3, &b, 1); /* register 3 holds sector 1 */
    CHECK_EQ(b, RNB_LEGACY_TOUCHING);
    CHECK_EQ(t.sector_class[0], RNB_SECTOR_CLASS_ROBOT);
    CHECK_EQ(t.range[0], 60);
    /* The robot drives off: no more bursts, and the sensor loses it. Read every 20 ms, as a
     * controller would, through what would have been the rest of the hold time. */
    rnb_sim_set_target(w, 0, 0, 0);
    for (int i = 0; i < 30; i++) {
        rnb_sim_run_us(w, 20000);
        t = read_telemetry();
        /* nothing here is beyond range, so an object without a range is no object */
        for (uint8_t k = 0; k < 8; k++)
            CHECK(t.range[k] != 0 || t.sector_class[k] == RNB_SECTOR_CLASS_NONE);
        CHECK(t.nearest_robot_id == RNB_ROBOT_ID_NONE || t.nearest_robot_range != 0);
    }
    CHECK_EQ(t.sector_class[0], RNB_SECTOR_CLASS_NONE);
    CHECK_EQ(t.nearest_robot_id, RNB_ROBOT_ID_NONE);
}

static void the_robot_emits_its_id_and_never_hears_itself(void)
{
    rnb_sim_init(w, 0, 13);
    write_config(9, 200, 25);
    for (uint8_t k = 0; k < 8; k++)
        rnb_sim_set_target(w, k, 1, 120); /* walls all round reflect our own bursts */
    rnb_sim_run_us(w, 1280000);
    /* one burst per 128 ms frame */
    CHECK(w->bursts_emitted >= 9 && w->bursts_emitted <= 11);
    rnb_telemetry_t t = read_telemetry();
    for (uint8_t k = 0; k < 8; k++)
        CHECK_EQ(t.sector_class[k], RNB_SECTOR_CLASS_OBSTACLE);
}

static void emission_is_switched_off_by_command_and_back_on_by_the_heartbeat(void)
{
    rnb_sim_init(w, 0, 14);
    write_command(0);
    uint32_t before = w->bursts_emitted;
    rnb_sim_run_us(w, 500000);
    CHECK_EQ(w->bursts_emitted, before);
    rnb_telemetry_t t = read_telemetry();
    CHECK(t.status & RNB_STATUS_EMITTER_OFF);
    /* No command for command_timeout_ms (1 s): the command block resets, emission resumes. */
    rnb_sim_run_us(w, 1500000);
    t = read_telemetry();
    CHECK(t.status & RNB_STATUS_CMD_TIMEOUT);
    CHECK(!(t.status & RNB_STATUS_EMITTER_OFF));
    CHECK(w->bursts_emitted > before);
}

static void a_dead_sensor_shows_in_status_and_its_sector_reads_no_data(void)
{
    rnb_sim_init(w, 1u << 5, 15);
    for (uint8_t k = 0; k < 8; k++)
        rnb_sim_set_target(w, k, 1, 150);
    rnb_sim_run_us(w, 300000);
    rnb_telemetry_t t = read_telemetry();
    CHECK_EQ(t.sensor_ok, 0xFF & ~(1u << 5));
    CHECK(t.status & RNB_STATUS_SENSOR_FAULT);
    CHECK_EQ(t.sector_class[5], RNB_SECTOR_CLASS_NO_DATA);
    CHECK_EQ(t.range[5], 0);
    CHECK_EQ(t.sector_class[4], RNB_SECTOR_CLASS_OBSTACLE);
    CHECK_EQ(t.sector_class[6], RNB_SECTOR_CLASS_OBSTACLE);
    uint8_t b;
    rnb_sim_master_read(w, 7, &b, 1); /* register 7 holds sector 5: no data */
    CHECK_EQ(b, RNB_LEGACY_NO_DATA);
}

static void configuration_changes_the_reach_and_the_rate(void)
{
    rnb_sim_init(w, 0, 16);
    rnb_sim_set_target(w, 1, 1, 150);
    rnb_sim_run_us(w, 300000);
    CHECK_EQ(read_telemetry().sector_class[1], RNB_SECTOR_CLASS_OBSTACLE);
    write_config(0, 100, 10);
    uint32_t scans = rnb_sim_run_us(w, 1000000);
    rnb_telemetry_t t = read_telemetry();
    CHECK_EQ(t.sector_class[1], RNB_SECTOR_CLASS_NONE);
    CHECK(scans >= 9 && scans <= 11);
}

static void bearings_are_in_milliradians_from_minus_pi_to_pi(void)
{
    CHECK_EQ(rnb_bearing_mrad(0), 0);
    CHECK_EQ(rnb_bearing_mrad(4500), 785);
    CHECK_EQ(rnb_bearing_mrad(9000), 1571);
    CHECK_EQ(rnb_bearing_mrad(18000), -3142);
    CHECK_EQ(rnb_bearing_mrad(27000), -1571);
    CHECK_EQ(rnb_bearing_mrad(33750), -393);
}

static void the_identity_is_readable_before_the_first_scan(void)
{
    rnb_sim_init(w, 0, 11);
    uint8_t fw[4];
    rnb_sim_master_read(w, RNB_REG_FW_MAJOR, fw, sizeof fw);
    CHECK_EQ(fw[0], RNB_FW_MAJOR);
    CHECK_EQ(fw[1], RNB_FW_MINOR);
    CHECK_EQ(fw[2], RNB_FW_PATCH);
    CHECK(fw[0] | fw[1] | fw[2]); /* never 0.0.0 */
}

/* One robot's scene run twice from the same seed, the main loop spinning and then sleeping
 * whenever the core says nothing is due before the next tick (board/main.c): the same scans,
 * the same bursts, the same robot heard, with most of the passes gone. */
typedef struct {
    uint32_t scans, bursts, passes, sleeps;
    rnb_telemetry_t t;
} scene_t;

static scene_t run_scene(uint8_t sleep)
{
    rnb_sim_init(w, 0, 21);
    w->sleep_when_quiet = sleep;
    write_config(3, 200, 25);
    for (uint8_t k = 0; k < 8; k++)
        rnb_sim_set_target(w, k, 1, (uint8_t)(50 + 12 * k));
    scene_t r = {0};
    for (int i = 0; i < 6; i++) {
        rnb_sim_hear(w, 2, 42, 5000u + 3000u * (uint32_t)i);
        r.scans += rnb_sim_run_us(w, 128000);
    }
    r.bursts = w->bursts_emitted;
    r.passes = w->passes;
    r.sleeps = w->sleeps;
    r.t = read_telemetry();
    return r;
}

static void a_board_that_sleeps_when_quiet_scans_emits_and_hears_as_one_that_spins(void)
{
    scene_t spin = run_scene(0), sleep = run_scene(1);
    CHECK_EQ(spin.sleeps, 0);
    CHECK(sleep.sleeps > 0);
    CHECK(sleep.passes * 2u < spin.passes);
    CHECK_EQ(sleep.scans, spin.scans);
    CHECK_EQ(sleep.bursts, spin.bursts);
    CHECK(spin.bursts >= 5);
    CHECK_EQ(spin.t.robot_id_seen[2], 42);
    CHECK_EQ(sleep.t.robot_id_seen[2], 42);
    CHECK(memcmp(spin.t.range, sleep.t.range, sizeof spin.t.range) == 0);
    CHECK(memcmp(spin.t.sector_class, sleep.t.sector_class, sizeof spin.t.sector_class) == 0);
}

/* The IR side never lets the board sleep while a decoder is inside a burst or a data frame
 * waits to go out; with emission off only the decoders keep it awake. */
static void the_board_stays_awake_while_ir_needs_it(void)
{
    static rnb_app_t app;
    rnb_app_init(&app, NULL, 0, 1000000u);
    uint32_t now = 1000000u;
    CHECK(rnb_app_ir_quiet_us(&app, now) == rnb_ir_tx_quiet_us(&app.tx, now));
    rnb_app_ir_edge(&app, 3, now + 10u, 1); /* a mark begins: some robot's burst */
    CHECK_EQ(rnb_app_ir_quiet_us(&app, now + 20u), 0);
    CHECK_EQ(rnb_app_quiet_us(&app, now + 20u), 0);
    rnb_app_init(&app, NULL, 0, now);
    app.emitter_enable = 0;
    CHECK_EQ(rnb_app_ir_quiet_us(&app, now), UINT32_MAX);
    const uint8_t payload[4] = {1, 2, 3, 4};
    rnb_ir_outbox_t o = {0};
    o.ir_tx_send = 1;
    o.ir_tx_seq = 7;
    o.ir_tx_len = sizeof payload;
    memcpy(o.ir_tx_payload, payload, sizeof payload);
    rnb_link_outbox(&app.link, (const uint8_t *)&o, app.own_id);
    CHECK_EQ(app.link.tx.n_queued, 1);
    CHECK_EQ(rnb_app_ir_quiet_us(&app, now), 0);
}

/* A board that has sent no data frame keeps sending its ID after 35.8 minutes of uptime, when
 * the microsecond clock passes 2^31: a signed "still within the guard after the last data
 * frame" test read the frame of time 0 as just ended there, and every burst was deferred. */
static void the_id_goes_out_after_the_microsecond_clock_passes_2_to_the_31(void)
{
    static rnb_app_t app;
    uint32_t now = 0x80000000u + 5000u;
    rnb_app_init(&app, NULL, 0, now);
    uint32_t bursts = 0;
    for (uint32_t t = 0; t < 3u * RNB_IR_FRAME_US; t += 100u)
        bursts += rnb_app_ir_poll(&app, now + t) == RNB_APP_IR_BURST;
    CHECK(bursts >= 2u);
    CHECK_EQ(app.tx.bursts_deferred, 0);
}

/* Polls every 100 us from *now to the end of the next ID slot (then *now is there), with
 * marks of 1 T every 3 T whose last one ends 1 T before the slot (with_marks); returns the
 * bursts sent. */
static uint32_t bursts_around_the_slot(rnb_app_t *app, uint32_t *now, int with_marks)
{
    const uint32_t T = RNB_IR_T_US;
    uint32_t slot = *now + rnb_ir_tx_quiet_us(&app->tx, *now);
    uint32_t mark = slot - 11u * T, bursts = 0, t = *now;
    for (; t < slot + RNB_IR_SLOT_US; t += 100u) {
        while (with_marks && mark + T <= t && mark < slot - T) {
            rnb_app_ir_edge(app, 2, mark, 1);
            rnb_app_ir_edge(app, 2, mark + T, 0);
            mark += 3u * T;
        }
        bursts += rnb_app_ir_poll(app, t) == RNB_APP_IR_BURST;
    }
    *now = t;
    return bursts;
}

/* Marks that no decoder takes for a burst or a frame (what is left of a data frame broken here
 * once its sender has finished, or a stray carrier) still hold the scheduled ID burst until
 * every receiver has been quiet for 8 T, as a data frame waits (listen before talk). */
/* The two IR tests' boards (one pair of statics: the QEMU test image's RAM is small) */
static rnb_app_t ir_boards[2];

static void the_id_burst_waits_for_8_t_of_silence_after_any_mark(void)
{
    rnb_app_t *a = &ir_boards[0];
    uint32_t now = 3000000u;
    rnb_app_init(a, NULL, 0, now);
    CHECK_EQ(bursts_around_the_slot(a, &now, 0), 1); /* the schedule under way */
    uint32_t deferred = a->tx.bursts_deferred;
    CHECK_EQ(bursts_around_the_slot(a, &now, 1), 0);
    CHECK_EQ(a->tx.bursts_deferred, deferred + 1u);
    CHECK(!rnb_link_rx_busy(&a->link)); /* no decoder was inside anything at the slot */
    CHECK_EQ(bursts_around_the_slot(a, &now, 0), 1); /* silence: the next slot's burst */
}

/* A data frame that breaks at this board's receiver (here one mark 3 T long, mid-frame) is
 * answered at once with the board's ID burst, off its schedule, while the sender is still on
 * air: the sender senses the carrier in its spaces, aborts and retries (frames are not
 * acknowledged; a receiver that stayed silent would lose the frame). A frame heard whole is
 * not answered. */
static uint32_t play_frame(rnb_app_t *rx, const uint8_t *f, uint8_t n, uint32_t t0,
                           uint16_t broken_mark, uint32_t *burst_at)
{
    uint32_t t = t0, poll = t0;
    uint16_t mark = 0;
    *burst_at = 0;
    for (uint16_t i = 0; i < RNB_IRD_ENTRIES(n); i++) {
        uint32_t d = rnb_ird_units(f, n, i) * RNB_IR_T_US;
        for (; poll < t; poll += 100u)
            if (rnb_app_ir_poll(rx, poll) == RNB_APP_IR_BURST && !*burst_at)
                *burst_at = poll;
        if ((i & 1u) == 0) {
            rnb_app_ir_edge(rx, 1, t, 1);
            rnb_app_ir_edge(rx, 1, t + d + (mark == broken_mark ? 2u * RNB_IR_T_US : 0u), 0);
            mark++;
        }
        t += d;
    }
    for (; poll < t + 3000u; poll += 100u) /* the stop mark's result */
        if (rnb_app_ir_poll(rx, poll) == RNB_APP_IR_BURST && !*burst_at)
            *burst_at = poll;
    return t;
}

static void a_frame_that_breaks_here_is_answered_at_once_so_its_sender_retries(void)
{
    rnb_app_t *sender = &ir_boards[0], *receiver = &ir_boards[1];
    uint32_t now = 2000000u;
    rnb_app_init(sender, NULL, 0, now);
    rnb_app_init(receiver, NULL, 0, now);
    rnb_ir_outbox_t o = {0};
    o.ir_tx_send = 1;
    o.ir_tx_seq = 3;
    o.ir_tx_len = 40;
    rnb_link_outbox(&sender->link, (const uint8_t *)&o, 7);
    while (rnb_app_ir_poll(sender, now) != RNB_APP_IR_DATA)
        now += 100u;
    uint8_t n;
    const uint8_t *f = rnb_app_data_frame(sender, &n);
    uint32_t burst_at, end;
    end = play_frame(receiver, f, n, now + 5000u, 0xFFFFu, &burst_at);
    CHECK_EQ(burst_at, 0); /* whole: no answer (the 8 T rule kept the ID slots off it too) */
    CHECK_EQ(receiver->link.frames_received, 1);
    uint32_t start = end + 200000u;
    end = play_frame(receiver, f, n, start, 60, &burst_at);
    CHECK(burst_at > start && burst_at < end);
    uint32_t mark_60 = start; /* the broken mark's start: the sum of the first 120 entries */
    for (uint16_t i = 0; i < 120u; i++)
        mark_60 += rnb_ird_units(f, n, i) * RNB_IR_T_US;
    CHECK(burst_at >= mark_60 && burst_at <= mark_60 + 4u * RNB_IR_T_US + 1000u);
}

void test_app_suite(void)
{
    the_id_burst_waits_for_8_t_of_silence_after_any_mark();
    a_frame_that_breaks_here_is_answered_at_once_so_its_sender_retries();
    a_board_that_sleeps_when_quiet_scans_emits_and_hears_as_one_that_spins();
    the_board_stays_awake_while_ir_needs_it();
    the_id_goes_out_after_the_microsecond_clock_passes_2_to_the_31();
    the_identity_is_readable_before_the_first_scan();
    every_scan_is_published_as_one_snapshot();
    a_robot_that_sends_its_id_is_told_from_an_obstacle();
    range_zero_only_ever_means_no_range_measured();
    the_robot_emits_its_id_and_never_hears_itself();
    emission_is_switched_off_by_command_and_back_on_by_the_heartbeat();
    a_dead_sensor_shows_in_status_and_its_sector_reads_no_data();
    configuration_changes_the_reach_and_the_rate();
    bearings_are_in_milliradians_from_minus_pi_to_pi();
}
