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

void test_app_suite(void)
{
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
