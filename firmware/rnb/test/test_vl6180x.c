/* The VL6180X driver against the register-level fake of the chip. */
#include <string.h>

#include "fake_vl6180x.h"
#include "rnb_sim.h"
#include "rnb_check.h"
#include "vl6180x.h"

/* The sensors of the shared test world (one static world for all tests, as on the QEMU image). */
static fake_bus_t *const bus = &rnb_test_world.bus;

static const vl6180x_timing_t timing = {RNB_TOF_DEFAULT_CONVERGENCE_MS, RNB_TOF_DEFAULT_AVERAGING};

static void powered_chip(fake_bus_t *b)
{
    fake_bus_init(b, 1);
    b->hw.set_enable(b, 0, 1);
    fake_bus_advance(b, RNB_TOF_BOOT_US);
}

static void init_loads_datasheet_settings_and_clears_fresh_flag(void)
{
    powered_chip(bus);
    fake_vl6180x_t *c = &bus->chips[0];
    CHECK_EQ(fake_reg(c, VL6180X_SYSTEM__FRESH_OUT_OF_RESET), 1);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    CHECK(fake_has_mandatory_settings(c));
    CHECK_EQ(fake_reg(c, VL6180X_SYSTEM__FRESH_OUT_OF_RESET), 0);
    CHECK_EQ(fake_reg(c, VL6180X_SYSRANGE__MAX_CONVERGENCE_TIME), RNB_TOF_DEFAULT_CONVERGENCE_MS);
    CHECK_EQ(fake_reg(c, VL6180X_READOUT__AVERAGING_SAMPLE_PERIOD), RNB_TOF_DEFAULT_AVERAGING);
    CHECK_EQ(fake_reg(c, VL6180X_SYSTEM__INTERRUPT_CONFIG_GPIO) & VL6180X_INT_RANGE_MASK,
             VL6180X_INT_RANGE_NEW_SAMPLE);
}

static void init_of_a_running_sensor_does_not_reload_private_settings(void)
{
    powered_chip(bus);
    fake_vl6180x_t *c = &bus->chips[0];
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    fake_forget_writes(c);
    vl6180x_timing_t slower = {20, 48};
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &slower), VL6180X_OK);
    CHECK(!fake_was_written(c, 0x0207));
    CHECK_EQ(fake_reg(c, VL6180X_SYSRANGE__MAX_CONVERGENCE_TIME), 20);
}

static void address_change_moves_the_sensor(void)
{
    powered_chip(bus);
    CHECK_EQ(vl6180x_set_address(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, 0x35), VL6180X_OK);
    CHECK_EQ(vl6180x_probe(&bus->hw.bus, 0x35), VL6180X_OK);
    CHECK_EQ(vl6180x_probe(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_ERR_NACK);
    /* I2C reserves 0x00-0x07 and 0x78-0x7F. */
    CHECK_EQ(vl6180x_set_address(&bus->hw.bus, 0x35, 0x7A), VL6180X_ERR_BAD_ADDRESS);
    CHECK_EQ(vl6180x_probe(&bus->hw.bus, 0x35), VL6180X_OK);
    /* Shutdown makes the chip forget its address. */
    bus->hw.set_enable(bus, 0, 0);
    bus->hw.set_enable(bus, 0, 1);
    fake_bus_advance(bus, RNB_TOF_BOOT_US);
    CHECK_EQ(vl6180x_probe(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_OK);
}

static int wait_result(fake_bus_t *b, vl6180x_range_t *r, uint32_t limit_us)
{
    for (uint32_t t = 0; t < limit_us; t += 250) {
        int rc = vl6180x_poll_range(&b->hw.bus, VL6180X_DEFAULT_ADDRESS, r);
        if (rc != 0)
            return rc;
        fake_bus_advance(b, 250);
    }
    return 0;
}

static void single_shot_measures_a_target(void)
{
    powered_chip(bus);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    fake_set_target(bus, 0, 1, 87);
    CHECK_EQ(vl6180x_start_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_OK);
    vl6180x_range_t r = {0};
    /* Pre-calibration alone takes 3.2 ms: nothing can be ready at once. */
    CHECK_EQ(vl6180x_poll_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &r), 0);
    CHECK_EQ(wait_result(bus, &r, 50000), 1);
    CHECK_EQ(r.seen, VL6180X_SEEN_TARGET);
    CHECK_EQ(r.error_code, VL6180X_RANGE_NO_ERROR);
    CHECK_EQ(r.range_mm, 87);
    CHECK(r.return_rate > 0);
    /* The interrupt was cleared: the same sample is not reported twice. */
    CHECK_EQ(vl6180x_poll_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &r), 0);
}

static void empty_space_reads_as_nothing_after_max_convergence(void)
{
    powered_chip(bus);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    uint32_t t0 = bus->now_us;
    CHECK_EQ(vl6180x_start_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_OK);
    vl6180x_range_t r = {0};
    CHECK_EQ(wait_result(bus, &r, 50000), 1);
    CHECK_EQ(r.seen, VL6180X_SEEN_NOTHING);
    CHECK_EQ(r.error_code, VL6180X_RANGE_MAX_CONVERGENCE);
    /* The chip's own time for empty space (datasheet: 3.2 ms + max convergence + 1.3 ms +
     * n x 64.5 us), which the driver's worst case must cover, and the result seen within one
     * poll of it. */
    uint32_t chip_us = 3200u + timing.max_convergence_ms * 1000u + 1300u +
                       (timing.readout_averaging * 645u + 9u) / 10u;
    CHECK_EQ(fake_measurement_us(&bus->chips[0]), chip_us);
    CHECK(bus->now_us - t0 >= chip_us);
    /* plus the start write (~110 us) and at most one poll period (250 us + a ~160 us read) */
    CHECK(bus->now_us - t0 <= chip_us + 110u + 250u + 160u);
    CHECK(vl6180x_worst_case_measurement_us(&timing) >= chip_us);
}

/* The init asks for a VHV recalibration: the first range may start only once it is done and
 * the device reports ready, or the chip does not take the start. */
static void first_range_after_init_waits_for_vhv_and_ready(void)
{
    powered_chip(bus);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    CHECK_EQ(fake_reg(&bus->chips[0], VL6180X_SYSRANGE__VHV_RECALIBRATE) & 3u, 0);
    fake_set_target(bus, 0, 1, 60);
    CHECK_EQ(vl6180x_start_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_OK);
    CHECK_EQ(bus->chips[0].starts_lost, 0);
    vl6180x_range_t r = {0};
    CHECK_EQ(wait_result(bus, &r, 50000), 1);
    CHECK_EQ(r.range_mm, 60);
}

static void a_recalibration_that_never_ends_is_reported(void)
{
    powered_chip(bus);
    uint32_t t0 = bus->now_us;
    fake_poke(&bus->chips[0], VL6180X_SYSRANGE__VHV_RECALIBRATE, 0x03u);
    bus->chips[0].vhv_running = 1;
    bus->chips[0].vhv_until_us = t0 + 100000000u;
    fake_poke(&bus->chips[0], VL6180X_SYSTEM__FRESH_OUT_OF_RESET, 0); /* running sensor path */
    fake_poke(&bus->chips[0], VL6180X_RESULT__RANGE_STATUS, 0); /* never ready */
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_ERR_NOT_READY);
    CHECK(bus->now_us - t0 < 40000u); /* bounded: a few tens of ms of polling at most */
}

static void a_sensor_that_never_answers_is_reported(void)
{
    fake_bus_init(bus, 1);
    bus->chips[0].dead = 1;
    bus->hw.set_enable(bus, 0, 1);
    fake_bus_advance(bus, 5000);
    CHECK_EQ(vl6180x_probe(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_ERR_NACK);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_ERR_NACK);
    vl6180x_range_t r;
    CHECK_EQ(vl6180x_poll_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &r), VL6180X_ERR_NACK);
}

static void a_different_chip_at_the_address_is_refused(void)
{
    powered_chip(bus);
    fake_poke(&bus->chips[0], VL6180X_IDENTIFICATION__MODEL_ID, 0xEE);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_ERR_MODEL_ID);
    CHECK(!fake_has_mandatory_settings(&bus->chips[0]));
}

static void laser_self_test_failure_reads_as_fault(void)
{
    powered_chip(bus);
    CHECK_EQ(vl6180x_init(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS, &timing), VL6180X_OK);
    bus->chips[0].faulty_laser = 1;
    CHECK_EQ(vl6180x_start_range(&bus->hw.bus, VL6180X_DEFAULT_ADDRESS), VL6180X_OK);
    vl6180x_range_t r;
    CHECK_EQ(wait_result(bus, &r, 50000), 1);
    CHECK_EQ(r.seen, VL6180X_SEEN_FAULT);
}

static void every_range_error_code_has_a_meaning(void)
{
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_NO_ERROR), VL6180X_SEEN_TARGET);
    for (uint8_t e = 1; e <= 5; e++)
        CHECK_EQ(vl6180x_classify_error(e), VL6180X_SEEN_FAULT);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_EARLY_CONVERGENCE), VL6180X_SEEN_NOTHING);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_MAX_CONVERGENCE), VL6180X_SEEN_NOTHING);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_RAW_OVERFLOW), VL6180X_SEEN_NOTHING);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_OVERFLOW), VL6180X_SEEN_NOTHING);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_UNDERFLOW), VL6180X_SEEN_TOUCHING);
    CHECK_EQ(vl6180x_classify_error(VL6180X_RANGE_RAW_UNDERFLOW), VL6180X_SEEN_TOUCHING);
}

static void measurement_timing_follows_the_datasheet(void)
{
    /* 3.2 ms pre-calibration + 12 ms convergence + (1.3 ms + 48 * 64.5 us) averaging. */
    CHECK_EQ(vl6180x_worst_case_measurement_us(&timing), 3200 + 12000 + 1300 + 3096);
    CHECK_EQ(vl6180x_min_measurement_us(&timing), 3200 + 1300 + 3096);
}

void test_vl6180x_suite(void)
{
    init_loads_datasheet_settings_and_clears_fresh_flag();
    init_of_a_running_sensor_does_not_reload_private_settings();
    address_change_moves_the_sensor();
    single_shot_measures_a_target();
    empty_space_reads_as_nothing_after_max_convergence();
    first_range_after_init_waits_for_vhv_and_ready();
    a_recalibration_that_never_ends_is_reported();
    a_sensor_that_never_answers_is_reported();
    a_different_chip_at_the_address_is_refused();
    laser_self_test_failure_reads_as_fault();
    every_range_error_code_has_a_meaning();
    measurement_timing_follows_the_datasheet();
}
