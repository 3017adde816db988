/* IR robot identification: line code, decoder against generated receiver outputs, schedule. */
#include <string.h>

#include "ir_trains.h"
#include "rnb_check.h"
#include "rnb_ir.h"

/* A typical TSOP: the output follows the carrier ~150 us late and releases ~80 us late. */
#define ON_US 150u
#define OFF_US 80u

static int decode_one(const ir_marks_t *m, uint32_t end_us, int *id)
{
    rnb_ir_rx_t rx;
    rnb_ir_rx_init(&rx);
    return ir_feed(&rx, m, end_us, id, 1);
}

static void the_check_bits_catch_every_one_and_two_bit_error(void)
{
    for (unsigned id = 0; id < 256; id++) {
        uint16_t word = (uint16_t)((id << 4) | rnb_ir_crc4((uint8_t)id));
        for (unsigned a = 0; a < 12; a++) {
            for (unsigned b = a; b < 12; b++) {
                uint16_t bad = (uint16_t)(word ^ (1u << a) ^ (a == b ? 0u : (1u << b)));
                CHECK((bad & 0x0Fu) != rnb_ir_crc4((uint8_t)(bad >> 4)));
            }
        }
    }
}

static void a_burst_lasts_as_the_line_code_says(void)
{
    uint16_t d[RNB_IR_BURST_DURATIONS];
    CHECK_EQ(rnb_ir_encode(0x00, d), RNB_IR_BURST_DURATIONS);
    uint32_t total = 0, total_ff = 0;
    for (unsigned i = 0; i < RNB_IR_BURST_DURATIONS; i++)
        total += d[i];
    CHECK_EQ(d[0], 4 * RNB_IR_T_US);
    CHECK_EQ(d[1], 2 * RNB_IR_T_US);
    rnb_ir_encode(0xFF, d);
    for (unsigned i = 0; i < RNB_IR_BURST_DURATIONS; i++)
        total_ff += d[i];
    /* ID 0x00 has CRC 0: all-zero bits, the shortest frame; 0xFF has 8 + popcount(crc) ones. */
    CHECK_EQ(total, 31 * RNB_IR_T_US);
    CHECK(total_ff <= RNB_IR_MAX_BURST_US);
    CHECK(RNB_IR_MAX_BURST_US + RNB_IR_END_GAP_T * RNB_IR_T_US < RNB_IR_SLOT_US);
}

static void every_robot_id_decodes_through_a_distorting_receiver(void)
{
    uint32_t rng = 12345;
    for (unsigned id = 0; id < 256; id++) {
        ir_marks_t m = {0};
        /* TSOP datasheet limits at 38 kHz: output 7..15 carrier cycles late, output pulse
         * width = burst width -5..+6 cycles; plus +-30 us edge jitter */
        uint32_t on = 184u + ir_rand(&rng) % 211u;
        uint32_t off = on - 131u + ir_rand(&rng) % 290u;
        ir_add_burst(&m, (uint8_t)id, 1000, on, off, 30, &rng);
        int got = -1;
        CHECK_EQ(decode_one(&m, 30000, &got), 1);
        CHECK_EQ(got, (int)id);
    }
}

static void a_corrupted_bit_is_rejected_by_the_check_bits(void)
{
    /* Stretch one space by one T: a 0 becomes a 1 with perfectly legal timing. */
    for (unsigned id = 0; id < 256; id += 7) {
        for (unsigned bit = 0; bit < RNB_IR_FRAME_BITS; bit++) {
            ir_marks_t m = {0};
            uint32_t rng = 1;
            ir_add_burst(&m, (uint8_t)id, 1000, ON_US, OFF_US, 0, &rng);
            uint32_t period = m.start_us[bit + 2] - m.start_us[bit + 1];
            if (period != RNB_IR_BIT0_PERIOD_T * RNB_IR_T_US)
                continue;
            for (unsigned i = bit + 2; i < m.n; i++) {
                m.start_us[i] += RNB_IR_T_US;
                m.end_us[i] += RNB_IR_T_US;
            }
            rnb_ir_rx_t rx;
            rnb_ir_rx_init(&rx);
            int got = -1;
            CHECK_EQ(ir_feed(&rx, &m, 30000, &got, 1), 0);
            CHECK_EQ(rx.frames_bad_crc, 1);
        }
    }
}

static void a_burst_cut_short_is_rejected_and_the_next_one_decodes(void)
{
    ir_marks_t m = {0};
    uint32_t rng = 7;
    ir_add_burst(&m, 0x5A, 1000, ON_US, OFF_US, 20, &rng);
    m.n = 9; /* the sender turned away after seven bits */
    ir_add_burst(&m, 0x33, 20000, ON_US, OFF_US, 20, &rng);
    rnb_ir_rx_t rx;
    rnb_ir_rx_init(&rx);
    int ids[4];
    CHECK_EQ(ir_feed(&rx, &m, 40000, ids, 4), 1);
    CHECK_EQ(ids[0], 0x33);
    CHECK_EQ(rx.frames_bad_timing, 1);
}

static void overlapping_bursts_never_decode_to_a_wrong_id(void)
{
    static const uint8_t pairs[][2] = {{0x11, 0x2C}, {0x00, 0xFF}, {0x7E, 0x7F}, {0x03, 0xC0}};
    unsigned overlaps = 0, overlaps_decoded = 0, wrong = 0;
    for (unsigned p = 0; p < sizeof pairs / sizeof pairs[0]; p++) {
        for (uint32_t offset = 0; offset < 16000; offset += 37) {
            ir_marks_t m = {0};
            uint32_t rng = offset + 1;
            ir_add_burst(&m, pairs[p][0], 1000, ON_US, OFF_US, 30, &rng);
            uint32_t end_a = m.end_us[m.n - 1];
            ir_add_burst(&m, pairs[p][1], 1000 + offset, ON_US, OFF_US, 30, &rng);
            int overlapping = 1000 + offset + ON_US < end_a + RNB_IR_END_GAP_T * RNB_IR_T_US;
            ir_merge(&m);
            int ids[4];
            rnb_ir_rx_t rx;
            rnb_ir_rx_init(&rx);
            int n = ir_feed(&rx, &m, 40000, ids, 4);
            for (int i = 0; i < n && i < 4; i++)
                if (ids[i] != pairs[p][0] && ids[i] != pairs[p][1])
                    wrong++;
            if (overlapping) {
                overlaps++;
                overlaps_decoded += (unsigned)n;
            } else {
                CHECK_EQ(n, 2); /* one after the other: both robots are heard */
            }
        }
    }
    rnb_print("overlapping bursts: ");
    rnb_print_int((int32_t)overlaps);
    rnb_print(" cases, ");
    rnb_print_int((int32_t)overlaps_decoded);
    rnb_print(" decoded to a right ID, ");
    rnb_print_int((int32_t)wrong);
    rnb_print(" to a wrong one\n");
    CHECK_EQ(wrong, 0);
    CHECK(overlaps > 100);
}

static void receiver_noise_does_not_invent_robots(void)
{
    /* Flickering light and motor noise: random marks and spaces for ten seconds. */
    uint32_t rng = 99;
    unsigned decoded = 0;
    rnb_ir_rx_t rx;
    rnb_ir_rx_init(&rx);
    uint32_t t = 0;
    for (unsigned chunk = 0; chunk < 400; chunk++) {
        ir_marks_t m = {0};
        for (unsigned i = 0; i < IR_MAX_MARKS; i++) {
            t += 100u + ir_rand(&rng) % 1500u;
            m.start_us[m.n] = t;
            t += 100u + ir_rand(&rng) % 1500u;
            m.end_us[m.n] = t;
            m.n++;
        }
        int id;
        decoded += (unsigned)ir_feed(&rx, &m, t + 10, &id, 1);
    }
    CHECK_EQ(decoded, 0);
}

static void own_burst_is_blanked_and_a_neighbour_after_it_is_heard(void)
{
    rnb_ir_rx_t rx;
    rnb_ir_rx_init(&rx);
    ir_marks_t m = {0};
    uint32_t rng = 3;
    /* our own burst at t = 1000 leaks into the receiver; the neighbour sends 20 ms later */
    ir_add_burst(&m, 0x21, 1000, ON_US, OFF_US, 10, &rng);
    ir_add_burst(&m, 0x42, 21000, ON_US, OFF_US, 10, &rng);
    rnb_ir_rx_blank(&rx, 1000 + RNB_IR_MAX_BURST_US + RNB_IR_BLANK_GUARD_US);
    int ids[4];
    CHECK_EQ(ir_feed(&rx, &m, 45000, ids, 4), 1);
    CHECK_EQ(ids[0], 0x42);
}

static void one_burst_per_frame_in_the_robots_slot(void)
{
    rnb_ir_tx_t tx;
    rnb_ir_tx_init(&tx, 0x2A, 0);
    unsigned sent = 0;
    uint32_t last_frame = 0xFFFFFFFFu;
    for (uint32_t t = 0; t < 100 * RNB_IR_FRAME_US; t += 250) {
        if (rnb_ir_tx_poll(&tx, t, 0)) {
            uint32_t frame = t / RNB_IR_FRAME_US;
            uint32_t slot_start = frame * RNB_IR_FRAME_US + rnb_ir_slot(0x2A, frame) * RNB_IR_SLOT_US;
            CHECK(frame != last_frame);
            CHECK(t >= slot_start && t < slot_start + 1000);
            last_frame = frame;
            sent++;
        }
    }
    CHECK_EQ(sent, 100);
    tx.enabled = 0;
    unsigned sent_disabled = 0;
    for (uint32_t t = 100 * RNB_IR_FRAME_US; t < 120 * RNB_IR_FRAME_US; t += 250)
        sent_disabled += (unsigned)rnb_ir_tx_poll(&tx, t, 0);
    CHECK_EQ(sent_disabled, 0);
}

static void a_busy_channel_defers_the_burst(void)
{
    rnb_ir_tx_t tx;
    rnb_ir_tx_init(&tx, 9, 0);
    unsigned sent = 0;
    for (uint32_t t = 0; t < 10 * RNB_IR_FRAME_US; t += 250)
        sent += (unsigned)rnb_ir_tx_poll(&tx, t, 1);
    CHECK_EQ(sent, 0);
    CHECK_EQ(tx.bursts_deferred, 10);
}

static void robots_with_aligned_clocks_rarely_collide(void)
{
    /* Worst case for unsynchronised robots: frames exactly aligned. */
    static const uint8_t ids[][2] = {{1, 2}, {3, 11}, {8, 16}, {100, 228}};
    for (unsigned p = 0; p < 4; p++) {
        unsigned same = 0, run = 0, longest = 0;
        for (uint32_t f = 0; f < 2000; f++) {
            int collide = rnb_ir_slot(ids[p][0], f) == rnb_ir_slot(ids[p][1], f);
            same += (unsigned)collide;
            run = collide ? run + 1 : 0;
            if (run > longest)
                longest = run;
        }
        /* expected 1/8 of frames, never a long streak that would hide a robot */
        CHECK(same > 150 && same < 350);
        CHECK(longest <= 4);
    }
}

static void the_schedule_survives_the_clock_wrap(void)
{
    rnb_ir_tx_t tx;
    uint32_t t0 = 0xFFFFFFFFu - 5u * RNB_IR_FRAME_US;
    rnb_ir_tx_init(&tx, 77, t0);
    unsigned sent = 0;
    for (uint32_t i = 0; i < 10u * RNB_IR_FRAME_US; i += 250)
        sent += (unsigned)rnb_ir_tx_poll(&tx, t0 + i, 0);
    CHECK_EQ(sent, 10);
}

/* The ID schedule's quiet time ends at the start of the robot's slot: polled one microsecond
 * before it the schedule sends nothing, polled at it the burst goes out. */
static void the_id_schedule_is_quiet_until_the_robots_slot(void)
{
    for (uint8_t id = 0; id < 20; id++) {
        rnb_ir_tx_t tx;
        rnb_ir_tx_init(&tx, id, 1000u + 777u * id);
        uint32_t now = 1000u + 777u * id;
        for (int burst = 0; burst < 6; burst++) {
            uint32_t q = rnb_ir_tx_quiet_us(&tx, now);
            if (q > 0) {
                rnb_ir_tx_t early = tx;
                CHECK_EQ(rnb_ir_tx_poll(&early, now + q - 1u, 0), 0);
            }
            now += q;
            CHECK_EQ(rnb_ir_tx_quiet_us(&tx, now), 0);
            CHECK_EQ(rnb_ir_tx_poll(&tx, now, 0), 1);
            now += 1000u;
            CHECK(rnb_ir_tx_quiet_us(&tx, now) > 0); /* sent: quiet until the next frame's slot */
        }
    }
}

void test_ir_suite(void)
{
    the_id_schedule_is_quiet_until_the_robots_slot();
    the_check_bits_catch_every_one_and_two_bit_error();
    a_burst_lasts_as_the_line_code_says();
    every_robot_id_decodes_through_a_distorting_receiver();
    a_corrupted_bit_is_rejected_by_the_check_bits();
    a_burst_cut_short_is_rejected_and_the_next_one_decodes();
    overlapping_bursts_never_decode_to_a_wrong_id();
    receiver_noise_does_not_invent_robots();
    own_burst_is_blanked_and_a_neighbour_after_it_is_heard();
    one_burst_per_frame_in_the_robots_slot();
    a_busy_channel_defers_the_burst();
    robots_with_aligned_clocks_rarely_collide();
    the_schedule_survives_the_clock_wrap();
}
