/* Per-sector filtering and classification, the nearest robot/obstacle, the legacy window. */
#include <string.h>

#include "rnb_check.h"
#include "rnb_sectors.h"

/* The register map's reset configuration: 200 mm reach, 60 mm per scan, median of 3. */
#define STEP_MM 60u
static const rnb_sectors_config_t cfg = {200, STEP_MM, 3, RNB_DEFAULT_ROBOT_HOLD_MS};

static rnb_tof_sample_t target(uint8_t mm)
{
    return (rnb_tof_sample_t){VL6180X_SEEN_TARGET, mm, 100};
}

static const rnb_tof_sample_t nothing = {VL6180X_SEEN_NOTHING, 255, 0};
static const rnb_tof_sample_t fault = {VL6180X_SEEN_FAULT, 0, 0};

/* Feeds the same samples to all sectors but sector k, which gets s. */
static void refresh(rnb_sectors_t *s, uint8_t k, rnb_tof_sample_t v, uint32_t now_ms)
{
    rnb_tof_sample_t all[RNB_N_SECTORS];
    for (uint8_t i = 0; i < RNB_N_SECTORS; i++)
        all[i] = nothing;
    all[k] = v;
    rnb_sectors_update(s, all, now_ms);
}

static void the_pi_driver_read_order_gives_sectors_front_first_counter_clockwise(void)
{
    static const uint8_t pi_read_order[8] = {4, 3, 2, 1, 0, 7, 6, 5};
    for (uint8_t i = 0; i < 8; i++)
        CHECK_EQ(rnb_legacy_sector_of_register(pi_read_order[i]), i);
}

static void legacy_levels_grow_as_the_object_nears(void)
{
    rnb_sector_out_t o = {0, RNB_CLASS_OBSTACLE, RNB_ROBOT_ID_NONE, 0};
    o.range_mm = 0; /* touching */
    CHECK_EQ(rnb_legacy_byte(&o, 200), 7);
    o.range_mm = 28; /* 200 / 7 = 28.6 mm per level */
    CHECK_EQ(rnb_legacy_byte(&o, 200), 7);
    o.range_mm = 29;
    CHECK_EQ(rnb_legacy_byte(&o, 200), 6);
    o.range_mm = 199; /* the farthest seventh of the reach */
    CHECK_EQ(rnb_legacy_byte(&o, 200), 1);
    o.range_mm = RNB_RANGE_NONE;
    o.cls = RNB_CLASS_NONE;
    CHECK_EQ(rnb_legacy_byte(&o, 200), 0);
    o.cls = RNB_CLASS_NO_DATA;
    CHECK_EQ(rnb_legacy_byte(&o, 200), RNB_LEGACY_NO_DATA);
    o.cls = RNB_CLASS_ROBOT;
    CHECK_EQ(rnb_legacy_byte(&o, 200), 128); /* a robot heard beyond time-of-flight range */
    o.range_mm = 50;
    CHECK_EQ(rnb_legacy_byte(&o, 200), 128 + 6);
    /* Linear in range and never increasing with it; every byte but no-data is one the lab's
     * package accepts: 0..7 or 128..135. */
    for (uint8_t c = 0; c < 3; c++) {
        uint8_t prev = 0xFF;
        for (uint32_t r = 0; r <= 0xFFFF; r += 1) {
            rnb_sector_out_t x = {(uint16_t)r, c, 1, 0};
            uint8_t b = rnb_legacy_byte(&x, 200);
            CHECK(b <= 7 || (b >= 128 && b <= 135));
            uint8_t level = b & 0x7Fu;
            if (prev != 0xFF && level > prev)
                CHECK(0);
            if (r < 200 && c != RNB_CLASS_NONE)
                CHECK_EQ(level, 7 - (int32_t)r * 7 / 200);
            prev = level;
            if (r > 300)
                r += 97;
        }
    }
}

static void the_window_puts_each_sector_where_the_pi_expects_it(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    rnb_tof_sample_t all[8];
    for (uint8_t k = 0; k < 8; k++)
        all[k] = target((uint8_t)(k * 25)); /* sector k at k * 25 mm: level 7 - k * 175 / 200 */
    all[7] = nothing;
    rnb_sectors_heard(&s, 2, 0x10, 0x01, 0);
    for (int i = 0; i < 3; i++)
        rnb_sectors_update(&s, all, 10);
    uint8_t w[8];
    rnb_legacy_window(&s, w);
    CHECK_EQ(w[4], 7);       /* front, touching */
    CHECK_EQ(w[3], 7);       /* sector 1: 25 mm is still the nearest level */
    CHECK_EQ(w[2], 128 + 6); /* sector 2: robot at 50 mm */
    CHECK_EQ(w[1], 5);       /* sector 3: 75 mm */
    CHECK_EQ(w[0], 4);       /* sector 4, behind: 100 mm */
    CHECK_EQ(w[7], 3);       /* sector 5: 125 mm */
    CHECK_EQ(w[6], 2);       /* sector 6: 150 mm */
    CHECK_EQ(w[5], 0);       /* sector 7: nothing */
}

static void one_spurious_echo_or_one_dropout_never_reaches_the_output(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    for (int i = 0; i < 4; i++)
        refresh(&s, 0, nothing, 0);
    refresh(&s, 0, target(30), 0); /* a glint */
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
    refresh(&s, 0, nothing, 0);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);

    for (int i = 0; i < 4; i++)
        refresh(&s, 1, target(120), 0);
    CHECK_EQ(s.out[1].range_mm, 120);
    refresh(&s, 1, nothing, 0); /* one lost return */
    CHECK_EQ(s.out[1].cls, RNB_CLASS_OBSTACLE);
    CHECK_EQ(s.out[1].range_mm, 120);
}

static void range_steps_are_rate_limited_but_a_new_obstacle_is_not(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    for (int i = 0; i < 4; i++)
        refresh(&s, 0, target(180), 0);
    refresh(&s, 0, target(60), 0);
    CHECK_EQ(s.out[0].range_mm, 180); /* median still 180 */
    refresh(&s, 0, target(60), 0);
    CHECK_EQ(s.out[0].range_mm, 180 - STEP_MM);
    refresh(&s, 0, target(60), 0);
    CHECK_EQ(s.out[0].range_mm, 180 - 2 * STEP_MM);
    for (int i = 0; i < 4; i++)
        refresh(&s, 0, target(60), 0);
    CHECK_EQ(s.out[0].range_mm, 60);

    /* Out of nothing, an obstacle shows at its true range as soon as two samples agree. */
    for (int i = 0; i < 4; i++)
        refresh(&s, 3, nothing, 0);
    refresh(&s, 3, target(40), 0);
    refresh(&s, 3, target(40), 0);
    CHECK_EQ(s.out[3].cls, RNB_CLASS_OBSTACLE);
    CHECK_EQ(s.out[3].range_mm, 40);
}

static void a_longer_median_window_rides_out_longer_bursts_of_glints(void)
{
    rnb_sectors_t s;
    rnb_sectors_config_t c5 = cfg;
    c5.median_window = 5;
    rnb_sectors_init(&s, &c5);
    for (int i = 0; i < 6; i++)
        refresh(&s, 0, nothing, 0);
    refresh(&s, 0, target(30), 0);
    refresh(&s, 0, target(30), 0); /* two glints in a row pass a 3-window, not a 5-window */
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
    refresh(&s, 0, target(30), 0);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_OBSTACLE);
    /* A window of one is no filter at all. */
    c5.median_window = 1;
    rnb_sectors_configure(&s, &c5);
    refresh(&s, 0, nothing, 0);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
}

static void touching_reads_as_zero_and_beyond_max_range_as_nothing(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    rnb_tof_sample_t touching = {VL6180X_SEEN_TOUCHING, 0, 0};
    for (int i = 0; i < 3; i++)
        refresh(&s, 0, touching, 0);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_OBSTACLE);
    CHECK_EQ(s.out[0].range_mm, 0);
    for (int i = 0; i < 3; i++)
        refresh(&s, 0, target(230), 0);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
    CHECK_EQ(s.out[0].range_mm, RNB_RANGE_NONE);
}

static void a_heard_robot_is_a_robot_until_the_hold_time_passes(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    for (int i = 0; i < 3; i++)
        refresh(&s, 2, target(70), 0);
    CHECK_EQ(s.out[2].cls, RNB_CLASS_OBSTACLE);
    CHECK_EQ(s.out[2].robot_id, RNB_ROBOT_ID_NONE);
    rnb_sectors_heard(&s, 2, 17, 5, 100);
    refresh(&s, 2, target(70), 120);
    CHECK_EQ(s.out[2].cls, RNB_CLASS_ROBOT);
    CHECK_EQ(s.out[2].robot_id, 17);
    CHECK_EQ(s.out[2].range_mm, 70);
    refresh(&s, 2, target(70), 100 + RNB_DEFAULT_ROBOT_HOLD_MS);
    CHECK_EQ(s.out[2].cls, RNB_CLASS_ROBOT);
    refresh(&s, 2, target(70), 101 + RNB_DEFAULT_ROBOT_HOLD_MS);
    CHECK_EQ(s.out[2].cls, RNB_CLASS_OBSTACLE);
    /* Our own ID is our own burst bounced off a wall: still an obstacle. */
    rnb_sectors_heard(&s, 2, 5, 5, 600);
    refresh(&s, 2, target(70), 610);
    CHECK_EQ(s.out[2].cls, RNB_CLASS_OBSTACLE);
}

/* A robot drives away from a ranged position: once the sensor has lost it, the hold must not
 * keep it in the sector (the old core reported it "robot, no range" for the rest of the hold,
 * which the wire carried as range 0). Heard again beyond range, it is a robot again and the
 * hold bridges the gaps between its bursts. */
static void a_robot_that_drives_out_of_reach_is_not_held_in_the_sector(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    uint32_t t = 0;
    rnb_sectors_heard(&s, 0, 21, 1, t);
    for (uint8_t mm = 150; mm < 200; mm += 10, t += 40)
        refresh(&s, 0, target(mm), t);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_ROBOT);
    CHECK_EQ(s.nearest_robot.sector, 0);
    /* Out of reach: two empty samples win the median of three. Still within the hold time. */
    refresh(&s, 0, nothing, t);
    t += 40;
    refresh(&s, 0, nothing, t);
    CHECK(t < RNB_DEFAULT_ROBOT_HOLD_MS);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
    CHECK_EQ(s.out[0].range_mm, RNB_RANGE_NONE);
    CHECK_EQ(s.out[0].robot_id, RNB_ROBOT_ID_NONE);
    CHECK_EQ(s.nearest_robot.sector, RNB_SECTOR_NONE);
    uint8_t w[8];
    rnb_legacy_window(&s, w);
    CHECK_EQ(w[4], RNB_LEGACY_NOTHING); /* register 4 holds the front sector */

    /* Its next burst, from beyond time-of-flight range: a robot, range unknown, held across the
     * 240 ms a burst may take to come again. */
    t += 40;
    rnb_sectors_heard(&s, 0, 21, 1, t);
    uint32_t heard = t;
    for (; t <= heard + RNB_DEFAULT_ROBOT_HOLD_MS; t += 40) {
        refresh(&s, 0, nothing, t);
        CHECK_EQ(s.out[0].cls, RNB_CLASS_ROBOT);
        CHECK_EQ(s.out[0].range_mm, RNB_RANGE_NONE);
        CHECK_EQ(s.nearest_robot.range_mm, RNB_RANGE_NONE);
    }
    refresh(&s, 0, nothing, t);
    CHECK_EQ(s.out[0].cls, RNB_CLASS_NONE);
}

/* Without a median (window 1) a single lost return of a held robot reaches the output: the
 * sector is empty for that scan, and the robot is a robot again when the sensor finds it, never
 * an obstacle in between. */
static void a_held_robot_lost_for_one_scan_comes_back_as_a_robot(void)
{
    rnb_sectors_t s;
    rnb_sectors_config_t c1 = cfg;
    c1.median_window = 1;
    rnb_sectors_init(&s, &c1);
    rnb_sectors_heard(&s, 3, 9, 1, 0);
    refresh(&s, 3, target(90), 10);
    CHECK_EQ(s.out[3].cls, RNB_CLASS_ROBOT);
    refresh(&s, 3, nothing, 50);
    CHECK_EQ(s.out[3].cls, RNB_CLASS_NONE);
    refresh(&s, 3, target(92), 90);
    CHECK_EQ(s.out[3].cls, RNB_CLASS_ROBOT);
    CHECK_EQ(s.out[3].robot_id, 9);
    CHECK_EQ(s.out[3].range_mm, 92);
}

static void a_sector_without_a_sensor_reads_no_data(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    for (int i = 0; i < 3; i++)
        refresh(&s, 4, target(50), 0);
    refresh(&s, 4, fault, 0);
    CHECK_EQ(s.out[4].cls, RNB_CLASS_NO_DATA);
    CHECK_EQ(s.out[4].range_mm, RNB_RANGE_NONE);
    CHECK_EQ(s.out[5].cls, RNB_CLASS_NONE);
    /* When the sensor returns, the old 50 mm does not come back with it. */
    refresh(&s, 4, nothing, 0);
    CHECK_EQ(s.out[4].cls, RNB_CLASS_NONE);
}

static void nearest_robot_and_obstacle_carry_their_bearing(void)
{
    rnb_sectors_t s;
    rnb_sectors_init(&s, &cfg);
    rnb_tof_sample_t all[8];
    for (uint8_t k = 0; k < 8; k++)
        all[k] = nothing;
    all[1] = target(150); /* obstacle */
    all[6] = target(90);  /* nearer obstacle, at 270 degrees */
    all[2] = target(80);  /* robot 33 seen by sectors 2 and 3 */
    all[3] = target(120);
    all[5] = target(60); /* robot 40 in sector 5 is nearer */
    for (int i = 0; i < 3; i++) {
        rnb_sectors_heard(&s, 2, 33, 1, 0);
        rnb_sectors_heard(&s, 3, 33, 1, 0);
        rnb_sectors_heard(&s, 5, 40, 1, 0);
        rnb_sectors_update(&s, all, 10);
    }
    CHECK_EQ(s.nearest_robot.sector, 5);
    CHECK_EQ(s.nearest_robot.robot_id, 40);
    CHECK_EQ(s.nearest_robot.range_mm, 60);
    CHECK_EQ(s.nearest_robot.bearing_cdeg, 22500);
    CHECK_EQ(s.nearest_obstacle.sector, 6);
    CHECK_EQ(s.nearest_obstacle.range_mm, 90);
    CHECK_EQ(s.nearest_obstacle.bearing_cdeg, 27000);

    /* Robot 40 leaves: robot 33, heard across the 2/3 boundary, is at 112.5 degrees. */
    all[5] = nothing;
    for (int i = 0; i < 3; i++) {
        rnb_sectors_heard(&s, 2, 33, 1, 500);
        rnb_sectors_heard(&s, 3, 33, 1, 500);
        rnb_sectors_update(&s, all, 510);
    }
    CHECK_EQ(s.nearest_robot.sector, 2);
    CHECK_EQ(s.nearest_robot.bearing_cdeg, 11250);

    /* Nothing around: both summaries say so. */
    for (uint8_t k = 0; k < 8; k++)
        all[k] = nothing;
    for (int i = 0; i < 3; i++)
        rnb_sectors_update(&s, all, 2000);
    CHECK_EQ(s.nearest_robot.sector, RNB_SECTOR_NONE);
    CHECK_EQ(s.nearest_obstacle.sector, RNB_SECTOR_NONE);
}

void test_sectors_suite(void)
{
    the_pi_driver_read_order_gives_sectors_front_first_counter_clockwise();
    legacy_levels_grow_as_the_object_nears();
    the_window_puts_each_sector_where_the_pi_expects_it();
    one_spurious_echo_or_one_dropout_never_reaches_the_output();
    range_steps_are_rate_limited_but_a_new_obstacle_is_not();
    a_longer_median_window_rides_out_longer_bursts_of_glints();
    touching_reads_as_zero_and_beyond_max_range_as_nothing();
    a_heard_robot_is_a_robot_until_the_hold_time_passes();
    a_robot_that_drives_out_of_reach_is_not_held_in_the_sector();
    a_held_robot_lost_for_one_scan_comes_back_as_a_robot();
    a_sector_without_a_sensor_reads_no_data();
    nearest_robot_and_obstacle_carry_their_bearing();
}
