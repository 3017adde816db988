/* The IR data link: frames through TSOP-like distortion, bit errors and collisions, the
 * sender's listen-before-talk, back-off and collision sense, and the registers end to end. */
#include <string.h>

#include "ir_trains.h"
#include "kobot_crc.h"
#include "rnb_check.h"
#include "rnb_irdata.h"
#include "rnb_sim.h"

#define MAX_MARKS (2u * (RNB_IRD_ENTRIES(RNB_IRD_MAX_FRAME) / 2u + 1u))

typedef struct {
    uint32_t start[MAX_MARKS], end[MAX_MARKS];
    uint16_t n;
} marks_t;

static marks_t ma;
static uint32_t rng = 12345u;

static int32_t jit(uint32_t j) { return (int32_t)(ir_rand(&rng) % (2u * j + 1u)) - (int32_t)j; }

/* The frame's marks as a receiver outputs them: starts delay_on late, ends delay_off late, each
 * edge +- jitter; shift_mark >= 0 moves that mark one T late (a symbol error). */
static void add_frame(marks_t *m, const uint8_t *f, uint8_t n, uint32_t t0, uint32_t on, uint32_t off,
                      uint32_t jitter, int shift_mark)
{
    uint32_t t = t0;
    uint16_t mark = 0;
    for (uint16_t i = 0; i < RNB_IRD_ENTRIES(n); i++) {
        uint32_t d = rnb_ird_units(f, n, i) * RNB_IR_T_US;
        if ((i & 1u) == 0) {
            uint32_t s = t + (mark == (uint16_t)shift_mark ? RNB_IR_T_US : 0u);
            m->start[m->n] = (uint32_t)((int32_t)(s + on) + jit(jitter));
            m->end[m->n] = (uint32_t)((int32_t)(s + d + off) + jit(jitter));
            m->n++;
            mark++;
        }
        t += d;
    }
}

/* Two senders at once: the union of their carriers (sorted, overlaps fused). */
static void merge(marks_t *m)
{
    for (uint16_t i = 1; i < m->n; i++) {
        uint32_t s = m->start[i], e = m->end[i];
        uint16_t j = i;
        while (j > 0 && m->start[j - 1u] > s) {
            m->start[j] = m->start[j - 1u];
            m->end[j] = m->end[j - 1u];
            j--;
        }
        m->start[j] = s;
        m->end[j] = e;
    }
    uint16_t out = 0;
    for (uint16_t i = 0; i < m->n; i++) {
        if (out && m->start[i] <= m->end[out - 1u]) {
            if (m->end[i] > m->end[out - 1u])
                m->end[out - 1u] = m->end[i];
        } else {
            m->start[out] = m->start[i];
            m->end[out] = m->end[i];
            out++;
        }
    }
    m->n = out;
}

/* Feeds the marks, polling every 100 us; returns the last non-empty result. */
static rnb_ird_result_t feed(rnb_ird_rx_t *rx, const marks_t *m, int *n_results)
{
    rnb_ird_result_t last = RNB_IRD_NONE;
    uint16_t next = 0;
    uint8_t in_mark = 0;
    *n_results = 0;
    uint32_t end = m->end[m->n - 1u] + 10000u;
    for (uint32_t t = (m->start[0] / 100u) * 100u; t < end; t += 100u) {
        while (next < m->n) {
            uint32_t e = in_mark ? m->end[next] : m->start[next];
            if (e > t)
                break;
            rnb_ird_rx_edge(rx, e, (uint8_t)!in_mark);
            if (in_mark)
                next++;
            in_mark = (uint8_t)!in_mark;
        }
        rnb_ird_result_t r = rnb_ird_rx_poll(rx, t);
        if (r != RNB_IRD_NONE) {
            last = r;
            (*n_results)++;
        }
    }
    return last;
}

static uint8_t make_frame(uint8_t *f, uint8_t len, uint8_t id)
{
    uint8_t payload[RNB_IRD_MAX_PAYLOAD], mac[4];
    for (uint8_t i = 0; i < len; i++)
        payload[i] = (uint8_t)ir_rand(&rng);
    for (uint8_t i = 0; i < 4; i++)
        mac[i] = (uint8_t)ir_rand(&rng);
    return rnb_ird_build(id, 1, (uint8_t)ir_rand(&rng), payload, len, mac, f);
}

static void a_frame_survives_tsop_distortion_bit_for_bit(void)
{
    static rnb_ird_rx_t rx;
    uint8_t f[RNB_IRD_MAX_FRAME];
    for (int trial = 0; trial < 60; trial++) {
        uint8_t len = (uint8_t)(trial % (RNB_IRD_MAX_PAYLOAD + 1));
        uint8_t n = make_frame(f, len, (uint8_t)(trial % 255));
        CHECK_EQ(n, len + RNB_IRD_OVERHEAD);
        ma.n = 0;
        /* starts 100..250 us late; widths as a TSOP38240's output pulse, the carrier burst's
         * -5/+6 cycles (Vishay doc 82492 and kin: -125..+150 us); +-30 us on every edge */
        uint32_t on = 100u + ir_rand(&rng) % 151u;
        add_frame(&ma, f, n, 5000, on, on - 125u + ir_rand(&rng) % 276u, 30, -1);
        rnb_ird_rx_init(&rx);
        int results;
        CHECK_EQ(feed(&rx, &ma, &results), RNB_IRD_FRAME);
        CHECK_EQ(results, 1);
        CHECK_EQ(rx.len, n);
        CHECK(memcmp(rx.buf, f, n) == 0);
    }
}

static void the_line_code_is_the_designs(void)
{
    uint8_t f[RNB_IRD_MAX_FRAME];
    memset(f, 0, sizeof f);
    /* all-zero bytes: every symbol the shortest (3 T); 0xFF: the longest (6 T) */
    CHECK_EQ(rnb_ird_airtime_us(f, 10), (4u + 2u + 40u * 3u + 1u) * RNB_IR_T_US);
    memset(f, 0xFF, sizeof f);
    CHECK_EQ(rnb_ird_airtime_us(f, 10), (4u + 2u + 40u * 6u + 1u) * RNB_IR_T_US);
    CHECK_EQ(rnb_ird_units(f, 10, 0), 4);
    CHECK_EQ(rnb_ird_units(f, 10, 1), 2);
    CHECK_EQ(rnb_ird_units(f, 10, (uint16_t)(RNB_IRD_ENTRIES(10) - 1u)), 1);
    CHECK_EQ(rnb_ird_units(f, 10, (uint16_t)RNB_IRD_ENTRIES(10)), 0);
    /* 0x1B = dibits 0,1,2,3: spaces of 2,3,4,5 T */
    f[0] = 0x1B;
    for (uint16_t k = 0; k < 4; k++)
        CHECK_EQ(rnb_ird_units(f, 10, (uint16_t)(3u + 2u * k)), 2 + k);
}

static void a_symbol_error_is_refused_never_delivered(void)
{
    static rnb_ird_rx_t rx;
    uint8_t f[RNB_IRD_MAX_FRAME];
    int refused = 0;
    for (int trial = 0; trial < 80; trial++) {
        uint8_t n = make_frame(f, (uint8_t)(trial % 49), 3);
        ma.n = 0;
        int mark = 1 + (int)(ir_rand(&rng) % (uint32_t)(RNB_IRD_SYMBOLS_PER_BYTE * n - 1u));
        add_frame(&ma, f, n, 5000, 150, 80, 20, mark);
        rnb_ird_rx_init(&rx);
        int results;
        rnb_ird_result_t r = feed(&rx, &ma, &results);
        CHECK(r != RNB_IRD_FRAME || memcmp(rx.buf, f, n) == 0);
        CHECK(r != RNB_IRD_FRAME); /* one moved mark changes two symbols: the CRC sees it */
        refused += r == RNB_IRD_BAD_CRC || r == RNB_IRD_BROKEN;
    }
    /* the rest broke inside the header: dropped without a count, like noise */
    CHECK(refused >= 40);
}

static void overlapping_frames_never_decode_to_wrong_bytes(void)
{
    static rnb_ird_rx_t rx;
    uint8_t f1[RNB_IRD_MAX_FRAME], f2[RNB_IRD_MAX_FRAME];
    int wrong = 0, broken = 0;
    for (int trial = 0; trial < 60; trial++) {
        uint8_t n1 = make_frame(f1, (uint8_t)(10 + trial % 39), 4);
        uint8_t n2 = make_frame(f2, (uint8_t)(trial % 49), 5);
        ma.n = 0;
        add_frame(&ma, f1, n1, 5000, 150, 80, 20, -1);
        add_frame(&ma, f2, n2, 5000u + 1000u + (ir_rand(&rng) % 30000u), 150, 80, 20, -1);
        merge(&ma);
        rnb_ird_rx_init(&rx);
        int results;
        rnb_ird_result_t r = feed(&rx, &ma, &results);
        if (r == RNB_IRD_FRAME && memcmp(rx.buf, f1, n1) != 0 && memcmp(rx.buf, f2, n2) != 0)
            wrong++;
        broken += r == RNB_IRD_BROKEN || r == RNB_IRD_BAD_CRC;
    }
    CHECK_EQ(wrong, 0);
    CHECK(broken >= 20); /* the others broke inside the first frame's header: not counted */
}

static void an_id_burst_is_no_data_frame(void)
{
    static rnb_ird_rx_t rx;
    ir_marks_t m = {{0}, {0}, 0};
    for (unsigned id = 0; id < 255u; id += 7u) {
        m.n = 0;
        ir_add_burst(&m, (uint8_t)id, 5000, 150, 80, 20, &rng);
        ma.n = 0;
        for (uint8_t i = 0; i < m.n; i++) {
            ma.start[ma.n] = m.start_us[i];
            ma.end[ma.n] = m.end_us[i];
            ma.n++;
        }
        rnb_ird_rx_init(&rx);
        int results;
        CHECK_EQ(feed(&rx, &ma, &results), RNB_IRD_NONE);
    }
}

static void the_sender_listens_backs_off_and_senses_collisions(void)
{
    static rnb_ird_tx_t tx;
    rnb_ird_frame_t f;
    f.len = make_frame(f.bytes, 20, 6);
    rnb_ird_tx_init(&tx, 99, 0);
    CHECK(rnb_ird_tx_queue(&tx, &f));
    CHECK(rnb_ird_tx_has_seq(&tx, f.bytes[2]));
    /* busy channel: never starts */
    uint32_t t = 0;
    for (; t < 50000u; t += 500u)
        CHECK(rnb_ird_tx_poll(&tx, t, 0, 1) != RNB_IRD_TX_START);
    /* idle: starts within LBT + (CW_MIN - 1) slots */
    uint32_t idle_from = t;
    int started = 0;
    for (; t < idle_from + 60000u && !started; t += 100u)
        started = rnb_ird_tx_poll(&tx, t, t - idle_from, 1) == RNB_IRD_TX_START;
    CHECK(started);
    CHECK(t - idle_from <= RNB_IRD_LBT_IDLE_US + RNB_IRD_CW_MIN * RNB_IRD_SLOT_US + 200u);
    /* its own carrier (receiver starts 150 us after its marks) is no collision */
    uint32_t t0 = tx.on_air_since_us;
    rnb_ird_tx_sense(&tx, t0 + 150u);
    CHECK(!tx.collided);
    /* a mark starting in its first data space, 1.5 T + 200 us after its own mark, is one */
    rnb_ird_tx_sense(&tx, t0 + 6u * RNB_IR_T_US + RNB_IR_T_US + RNB_IR_T_US / 2u + 200u);
    CHECK(tx.collided);
    CHECK_EQ(rnb_ird_tx_poll(&tx, t + 100u, 0, 1), RNB_IRD_TX_ABORTED);
    CHECK_EQ(tx.cw, 2u * RNB_IRD_CW_MIN);
    /* collide on every attempt: given up after RNB_IRD_MAX_ATTEMPTS */
    int gave_up = 0;
    for (t += 200u; t < 10000000u && !gave_up; t += 100u) {
        rnb_ird_tx_event_t ev = rnb_ird_tx_poll(&tx, t, 100000u, 1);
        if (ev == RNB_IRD_TX_START)
            rnb_ird_tx_sense(&tx, t + 6u * RNB_IR_T_US + 2u * RNB_IR_T_US);
        gave_up = ev == RNB_IRD_TX_GAVE_UP;
    }
    CHECK(gave_up);
    CHECK_EQ(tx.n_queued, 0);
    CHECK_EQ(tx.cw, RNB_IRD_CW_MIN);
}

/* ---- end to end through the register map of the test world */
static rnb_sim_t *const w = &rnb_test_world;

static uint16_t read_status(void)
{
    uint8_t raw[RNB_BLOCK_TELEMETRY_SIZE];
    rnb_sim_master_read(w, RNB_BLOCK_TELEMETRY_OFFSET, raw, sizeof raw);
    return (uint16_t)(raw[RNB_REG_STATUS - RNB_BLOCK_TELEMETRY_OFFSET] |
                      raw[RNB_REG_STATUS - RNB_BLOCK_TELEMETRY_OFFSET + 1] << 8);
}

static rnb_ir_inbox_t read_inbox(void)
{
    uint8_t raw[RNB_BLOCK_IR_INBOX_SIZE];
    rnb_sim_master_read(w, RNB_BLOCK_IR_INBOX_OFFSET, raw, sizeof raw);
    CHECK(kobot_block_check_ok(RNB_I2C_ADDRESS, RNB_BLOCK_IR_INBOX_OFFSET, raw, sizeof raw));
    rnb_ir_inbox_t b;
    memcpy(&b, raw, sizeof b);
    return b;
}

static void send_outbox(uint8_t seq, uint8_t len)
{
    rnb_ir_outbox_t o;
    memset(&o, 0, sizeof o);
    o.ir_tx_send = 1;
    o.ir_tx_type = 1;
    o.ir_tx_seq = seq;
    o.ir_tx_len = len;
    for (uint8_t i = 0; i < len; i++)
        o.ir_tx_payload[i] = (uint8_t)(i * 7u + seq);
    o.ir_tx_mac[0] = 0xA5;
    rnb_sim_master_write(w, RNB_BLOCK_IR_OUTBOX_OFFSET, (const uint8_t *)&o, sizeof o);
}

static void command(uint16_t clear, uint8_t consume)
{
    rnb_command_t c = {clear, 1, consume, {0, 0}};
    rnb_sim_master_write(w, RNB_BLOCK_COMMAND_OFFSET, (const uint8_t *)&c, sizeof c);
}

static void a_frame_heard_lands_in_the_inbox_until_consumed(void)
{
    rnb_sim_init(w, 0, 77);
    uint8_t f[RNB_IRD_MAX_FRAME];
    uint8_t n = make_frame(f, 30, 9);
    rnb_sim_hear_frame(w, 2, 1, f, n, 1000);
    rnb_sim_run_us(w, 500000);
    rnb_ir_inbox_t b = read_inbox();
    CHECK_EQ(b.ir_rx_tag, 1);
    CHECK_EQ(b.ir_rx_sender, 9);
    CHECK_EQ(b.ir_rx_sector, 2);
    CHECK_EQ(b.ir_rx_len, 30);
    CHECK(memcmp(b.ir_rx_payload, f + 4, 30) == 0);
    CHECK(memcmp(b.ir_rx_mac, f + 34, 4) == 0);
    CHECK(read_status() & RNB_STATUS_IR_RECEIVED);
    command(0, 7); /* another tag: nothing */
    rnb_sim_run_us(w, 100000);
    CHECK_EQ(read_inbox().ir_rx_tag, 1);
    command(0, 1);
    rnb_sim_run_us(w, 100000);
    b = read_inbox();
    CHECK_EQ(b.ir_rx_tag, 0);
    CHECK_EQ(b.ir_rx_sender, 255);
    CHECK(!(read_status() & RNB_STATUS_IR_RECEIVED));
}

static void a_queued_frame_goes_on_air_and_sets_sent(void)
{
    rnb_sim_init(w, 0, 78);
    rnb_sim_run_us(w, 100000);
    send_outbox(5, 12);
    send_outbox(5, 12); /* a repeated write sends once */
    rnb_sim_run_us(w, 60000);
    CHECK(read_status() & RNB_STATUS_IR_TX_BUSY || w->frames_started == 1);
    rnb_sim_run_us(w, 600000);
    CHECK_EQ(w->frames_started, 1);
    uint8_t want[RNB_IRD_MAX_FRAME], payload[12], mac[4] = {0xA5, 0, 0, 0};
    for (uint8_t i = 0; i < 12; i++)
        payload[i] = (uint8_t)(i * 7u + 5u);
    uint8_t n = rnb_ird_build(w->app.own_id, 1, 5, payload, 12, mac, want);
    CHECK_EQ(w->frame_on_air.len, n);
    CHECK(memcmp(w->frame_on_air.bytes, want, n) == 0);
    uint16_t st = read_status();
    CHECK(st & RNB_STATUS_IR_SENT);
    CHECK(!(st & RNB_STATUS_IR_TX_BUSY));
    CHECK(!(st & RNB_STATUS_IR_COLLIDED));
    command(RNB_STATUS_IR_SENT, 0);
    rnb_sim_run_us(w, 100000);
    CHECK(!(read_status() & RNB_STATUS_IR_SENT));
    /* its own frame, leaking into its receivers, is not received */
    CHECK_EQ(read_inbox().ir_rx_tag, 0);
}

static void a_third_sender_makes_a_collision_that_is_retried(void)
{
    rnb_sim_init(w, 0, 79);
    rnb_sim_run_us(w, 100000);
    send_outbox(6, 40);
    /* run until our frame is on air, then another robot starts a frame in sector 4 */
    for (int i = 0; i < 2000 && w->frames_started == 0; i++)
        rnb_sim_run_us(w, 100);
    CHECK_EQ(w->frames_started, 1);
    uint8_t f[RNB_IRD_MAX_FRAME];
    uint8_t n = make_frame(f, 20, 11);
    rnb_sim_hear_frame(w, 4, 1, f, n, 3000);
    rnb_sim_run_us(w, 3000000);
    CHECK(w->frames_aborted >= 1);
    CHECK(w->frames_started >= 2); /* retried after back-off */
    uint16_t st = read_status();
    CHECK(st & RNB_STATUS_IR_COLLIDED);
    CHECK(st & RNB_STATUS_IR_SENT);
    uint8_t diag[RNB_BLOCK_DIAGNOSTICS_SIZE];
    rnb_sim_master_read(w, RNB_BLOCK_DIAGNOSTICS_OFFSET, diag, sizeof diag);
    uint16_t coll = (uint16_t)(diag[RNB_REG_ERR_IR_COLLISION - RNB_BLOCK_DIAGNOSTICS_OFFSET] |
                               diag[RNB_REG_ERR_IR_COLLISION - RNB_BLOCK_DIAGNOSTICS_OFFSET + 1] << 8);
    CHECK(coll >= 1);
}

void test_irdata_suite(void)
{
    the_line_code_is_the_designs();
    a_frame_survives_tsop_distortion_bit_for_bit();
    a_symbol_error_is_refused_never_delivered();
    overlapping_frames_never_decode_to_wrong_bytes();
    an_id_burst_is_no_data_frame();
    the_sender_listens_backs_off_and_senses_collisions();
    a_frame_heard_lands_in_the_inbox_until_consumed();
    a_queued_frame_goes_on_air_and_sets_sent();
    a_third_sender_makes_a_collision_that_is_retried();
}
