/* The ring of eight sensors: boot-time addressing, the measurement schedule, failures. */
#include <string.h>

#include "fake_vl6180x.h"
#include "rnb_sim.h"
#include "rnb_check.h"
#include "rnb_tof.h"

/* The sensors of the shared test world (one static world for all tests, as on the QEMU image). */
static fake_bus_t *const bus = &rnb_test_world.bus;

static const vl6180x_timing_t timing = {RNB_TOF_DEFAULT_CONVERGENCE_MS, RNB_TOF_DEFAULT_AVERAGING};

/* The firmware's main loop: one step, then 100 us of other work. Returns completed cycles. */
static uint32_t run(rnb_tof_t *tof, fake_bus_t *b, uint32_t duration_us)
{
    uint32_t end = b->now_us + duration_us, cycles = 0;
    while ((int32_t)(end - b->now_us) > 0) {
        cycles += (uint32_t)rnb_tof_step(tof);
        fake_bus_advance(b, 100);
    }
    return cycles;
}

static void boot_gives_each_sensor_its_own_address(void)
{
    fake_bus_init(bus, 8);
    rnb_tof_t tof;
    CHECK_EQ(rnb_tof_boot(&tof, &bus->hw, &timing), 0);
    CHECK_EQ(bus->address_conflicts, 0);
    for (uint8_t k = 0; k < 8; k++) {
        CHECK_EQ(bus->chips[k].address, RNB_TOF_BASE_ADDRESS + k);
        CHECK(fake_has_mandatory_settings(&bus->chips[k]));
        CHECK_EQ(fake_reg(&bus->chips[k], VL6180X_SYSTEM__FRESH_OUT_OF_RESET), 0);
    }
    /* Boot takes milliseconds, not seconds: the Pi must find the board ready quickly. */
    CHECK(bus->now_us < 100000);
}

static void a_dead_sensor_is_flagged_and_the_others_keep_working(void)
{
    fake_bus_init(bus, 8);
    bus->chips[3].dead = 1;
    for (uint8_t k = 0; k < 8; k++)
        fake_set_target(bus, k, 1, (uint8_t)(40 + 10 * k));
    rnb_tof_t tof;
    CHECK_EQ(rnb_tof_boot(&tof, &bus->hw, &timing), 1u << 3);
    /* The dead sensor is back in shutdown, so it could never answer on 0x29 later. */
    CHECK_EQ(bus->chips[3].enabled, 0);
    CHECK_EQ(bus->address_conflicts, 0);
    CHECK(run(&tof, bus, 200000) >= 3);
    for (uint8_t k = 0; k < 8; k++) {
        if (k == 3) {
            CHECK_EQ(tof.sample[k].seen, VL6180X_SEEN_FAULT);
        } else {
            CHECK_EQ(tof.sample[k].seen, VL6180X_SEEN_TARGET);
            CHECK_EQ(tof.sample[k].range_mm, 40 + 10 * k);
        }
    }
}

static void neighbouring_sensors_never_range_at_the_same_time(void)
{
    fake_bus_init(bus, 8);
    fake_set_target(bus, 2, 1, 60);
    fake_set_target(bus, 5, 1, 120);
    rnb_tof_t tof;
    rnb_tof_boot(&tof, &bus->hw, &timing);
    CHECK(run(&tof, bus, 300000) >= 6);
    CHECK_EQ(bus->neighbour_overlaps, 0);
}

static void ring_refreshes_at_20_hz_even_when_every_sector_is_empty(void)
{
    /* Empty space is the slow case: every sensor runs to its convergence limit. */
    fake_bus_init(bus, 8);
    rnb_tof_t tof;
    rnb_tof_boot(&tof, &bus->hw, &timing);
    uint32_t cycles = run(&tof, bus, 1000000);
    rnb_print("ring refresh, every sector empty: ");
    rnb_print_int((int32_t)cycles);
    rnb_print(" Hz (worst-case bound ");
    rnb_print_int((int32_t)rnb_tof_worst_case_cycle_us(&tof));
    rnb_print(" us per refresh, measured ");
    rnb_print_int((int32_t)tof.last_cycle_us);
    rnb_print(" us)\n");
    CHECK(cycles >= 20);
    CHECK(tof.last_cycle_us <= rnb_tof_worst_case_cycle_us(&tof));
    CHECK(rnb_tof_worst_case_cycle_us(&tof) <= 50000);
    for (uint8_t k = 0; k < 8; k++)
        CHECK_EQ(tof.sample[k].seen, VL6180X_SEEN_NOTHING);

    for (uint8_t k = 0; k < 8; k++)
        fake_set_target(bus, k, 1, 100);
    cycles = run(&tof, bus, 1000000);
    rnb_print("ring refresh, a target in every sector: ");
    rnb_print_int((int32_t)cycles);
    rnb_print(" Hz\n");
    CHECK(cycles >= 40);
}

static void the_configured_rate_paces_the_ring(void)
{
    fake_bus_init(bus, 8);
    rnb_tof_t tof;
    rnb_tof_boot(&tof, &bus->hw, &timing);
    rnb_tof_set_rate_hz(&tof, 10);
    uint32_t cycles = run(&tof, bus, 1000000);
    CHECK(cycles >= 9 && cycles <= 11);
    /* A rate above what the sensors can do means "as fast as possible". */
    rnb_tof_set_rate_hz(&tof, 1000);
    CHECK(run(&tof, bus, 1000000) >= 20);
}

static void a_sensor_that_stops_answering_is_taken_out_and_comes_back(void)
{
    fake_bus_init(bus, 8);
    for (uint8_t k = 0; k < 8; k++)
        fake_set_target(bus, k, 1, 90);
    rnb_tof_t tof;
    CHECK_EQ(rnb_tof_boot(&tof, &bus->hw, &timing), 0);
    run(&tof, bus, 100000);
    bus->chips[6].dead = 1; /* connector shaken loose */
    run(&tof, bus, 300000);
    CHECK(tof.fault_mask & (1u << 6));
    CHECK_EQ(tof.sample[6].seen, VL6180X_SEEN_FAULT);
    CHECK_EQ(tof.sample[5].seen, VL6180X_SEEN_TARGET);
    CHECK_EQ(tof.sample[7].seen, VL6180X_SEEN_TARGET);
    bus->chips[6].dead = 0;
    run(&tof, bus, 2 * RNB_TOF_RETRY_US + 100000);
    CHECK_EQ(tof.fault_mask, 0);
    CHECK_EQ(tof.sample[6].seen, VL6180X_SEEN_TARGET);
    CHECK_EQ(bus->chips[6].address, RNB_TOF_BASE_ADDRESS + 6);
    CHECK_EQ(bus->address_conflicts, 0);
}

static void a_laser_fault_takes_the_sensor_out_of_service(void)
{
    fake_bus_init(bus, 8);
    rnb_tof_t tof;
    rnb_tof_boot(&tof, &bus->hw, &timing);
    bus->chips[1].faulty_laser = 1;
    run(&tof, bus, 400000);
    CHECK(tof.fault_mask & (1u << 1));
    CHECK_EQ(tof.sample[1].seen, VL6180X_SEEN_FAULT);
    CHECK_EQ(tof.sample[0].seen, VL6180X_SEEN_NOTHING);
}

/* The independent watchdog must not fire during the boot: it is fed after each sensor, so the
 * longest stretch without a feed is one sensor's bring-up, whatever the rest of the ring does
 * (here two dead sensors, each given its three boot tries). */
static struct {
    uint32_t feeds, last_us, longest_us;
} feeds;

static void count_feed(void *ctx)
{
    uint32_t now = ((fake_bus_t *)ctx)->now_us;
    if (now - feeds.last_us > feeds.longest_us)
        feeds.longest_us = now - feeds.last_us;
    feeds.last_us = now;
    feeds.feeds++;
}

static void boot_feeds_the_watchdog_after_every_sensor(void)
{
    fake_bus_init(bus, 8);
    bus->chips[2].dead = 1;
    bus->chips[5].dead = 1;
    bus->hw.feed_watchdog = count_feed;
    memset(&feeds, 0, sizeof feeds);
    feeds.last_us = bus->now_us;
    rnb_tof_t tof;
    CHECK_EQ(rnb_tof_boot(&tof, &bus->hw, &timing), (1u << 2) | (1u << 5));
    CHECK_EQ(feeds.feeds, 8u);
    CHECK(bus->now_us - feeds.last_us < 1000u); /* the last feed ends the boot */
    /* one sensor's bring-up, far below the 500 ms minimum timeout at the fastest LSI */
    CHECK(feeds.longest_us < 60000u);
    CHECK(feeds.longest_us * 4u < bus->now_us); /* not one feed for the whole boot */
}

/* The ring's quiet time (for a main loop that sleeps) ends when its step next acts: a step
 * inside the quiet time touches neither the bus nor the schedule, and the step at its end
 * does; whole ring refreshes run in the time they take when the loop never sleeps. */
static void the_ring_is_quiet_exactly_until_its_next_step_acts(void)
{
    fake_bus_init(bus, 8);
    for (uint8_t k = 0; k < 8; k++)
        fake_set_target(bus, k, 1, (uint8_t)(40 + 15 * k));
    rnb_tof_t tof;
    rnb_tof_boot(&tof, &bus->hw, &timing);
    rnb_tof_set_rate_hz(&tof, 25);
    uint32_t quiet_steps = 0, acted_at_end = 0, ends = 0, cycles = 0;
    uint32_t end = bus->now_us + 400000u;
    while ((int32_t)(end - bus->now_us) > 0) {
        uint32_t q = rnb_tof_quiet_us(&tof, bus->now_us);
        if (q > 100u) {
            /* a step inside the quiet time: nothing on the bus, the same schedule after it */
            rnb_tof_t before = tof;
            uint32_t n = bus->transactions;
            CHECK_EQ(rnb_tof_step(&tof), 0);
            CHECK_EQ(bus->transactions, n);
            CHECK(memcmp(&before, &tof, sizeof tof) == 0);
            quiet_steps++;
            /* then asleep until the quiet time is over: that step does something */
            fake_bus_advance(bus, q);
            CHECK_EQ(rnb_tof_quiet_us(&tof, bus->now_us), 0);
            rnb_tof_t at_end = tof;
            n = bus->transactions;
            cycles += (uint32_t)rnb_tof_step(&tof);
            ends++;
            if (bus->transactions != n || memcmp(&at_end, &tof, sizeof tof) != 0)
                acted_at_end++;
        } else {
            cycles += (uint32_t)rnb_tof_step(&tof);
        }
        fake_bus_advance(bus, 100);
    }
    CHECK(quiet_steps > 20u);
    CHECK_EQ(acted_at_end, ends);
    CHECK(cycles >= 9u && cycles <= 11u); /* 25 Hz, as the spinning loop */
}

void test_tof_suite(void)
{
    the_ring_is_quiet_exactly_until_its_next_step_acts();
    boot_feeds_the_watchdog_after_every_sensor();
    boot_gives_each_sensor_its_own_address();
    a_dead_sensor_is_flagged_and_the_others_keep_working();
    neighbouring_sensors_never_range_at_the_same_time();
    ring_refreshes_at_20_hz_even_when_every_sector_is_empty();
    the_configured_rate_paces_the_ring();
    a_sensor_that_stops_answering_is_taken_out_and_comes_back();
    a_laser_fault_takes_the_sensor_out_of_service();
}
