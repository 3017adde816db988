#include "fake_vl6180x.h"

#include <string.h>

#define BYTE_NS 22500u /* 9 bit times at 400 kHz */

/* The chip's own timing, from the VL6180X datasheet (DocID026171, range timing and table 11),
 * written here independently of the driver's bound (core/vl6180x.c), which these figures
 * check: pre-calibration 3.2 ms before every range; then convergence, as long as the target
 * needs (a 3 % target at 50 mm: 4.35 ms; a white one: well under 1 ms) or, with no return,
 * the whole SYSRANGE__MAX_CONVERGENCE_TIME (AN4545 3.2.2); then readout averaging,
 * 1.3 ms + READOUT__AVERAGING_SAMPLE_PERIOD x 64.5 us. */
#define CHIP_PRECAL_US 3200u
#define CHIP_AVERAGING_BASE_NS 1300000u
#define CHIP_AVERAGING_STEP_NS 64500u
/* The manual VHV recalibration: the datasheet gives no duration; the fake takes a few
 * measurements' worth of pre-calibration, enough for a start issued too early to be lost. */
#define CHIP_VHV_US 2000u

static fake_reg_t *slot(fake_vl6180x_t *c, uint16_t reg, int create)
{
    uint64_t bit = (uint64_t)1u << (reg % 64u);
    /* A register has one slot and slots never move until a reset empties the table, so a
     * hint that still names this register is its slot (the ranging loop polls a handful of
     * registers thousands of times a second). */
    uint8_t *hint = &c->hint[reg % RNB_FAKE_HINTS];
    if (*hint < c->n_regs && c->regs[*hint].reg == reg)
        return &c->regs[*hint];
    /* newest first: the registers a ranging loop touches (start, clear, results) are added
     * after the boot-time settings */
    uint16_t *absent = &c->absent[reg % RNB_FAKE_HINTS];
    uint16_t key = (uint16_t)(reg + 1u); /* 0 for register 0xFFFF: never remembered as absent */
    if ((c->held & bit) && (key == 0u || *absent != key)) {
        for (uint8_t i = c->n_regs; i-- > 0;)
            if (c->regs[i].reg == reg) {
                *hint = i;
                return &c->regs[i];
            }
        *absent = key; /* not held: the next look at it ends here */
    }
    if (!create || c->n_regs >= RNB_FAKE_REGS)
        return 0;
    if (key != 0u && *absent == key)
        *absent = 0;
    c->held |= bit;
    *hint = c->n_regs;
    fake_reg_t *r = &c->regs[c->n_regs++];
    *r = (fake_reg_t){reg, 0, 0};
    return r;
}

uint8_t fake_reg(const fake_vl6180x_t *c, uint16_t reg)
{
    const fake_reg_t *r = slot((fake_vl6180x_t *)c, reg, 0);
    return r ? r->value : 0;
}

/* The chip's own updates of its result registers, none of which is a setting that
 * fake_has_mandatory_settings checks, so its cached answer stays. */
static void set_result(fake_vl6180x_t *c, uint16_t reg, uint8_t v)
{
    fake_reg_t *r = slot(c, reg, 1);
    if (r)
        r->value = v;
}

void fake_poke(fake_vl6180x_t *c, uint16_t reg, uint8_t v)
{
    c->mandatory_known = 0;
    set_result(c, reg, v);
}

int fake_was_written(const fake_vl6180x_t *c, uint16_t reg)
{
    const fake_reg_t *r = slot((fake_vl6180x_t *)c, reg, 0);
    return r && r->written;
}

void fake_forget_writes(fake_vl6180x_t *c)
{
    for (uint8_t i = 0; i < c->n_regs; i++)
        c->regs[i].written = 0;
    c->mandatory_known = 0;
}

static void chip_reset(fake_vl6180x_t *c)
{
    c->n_regs = 0;
    c->held = 0;
    fake_poke(c, VL6180X_IDENTIFICATION__MODEL_ID, VL6180X_MODEL_ID);
    fake_poke(c, VL6180X_SYSTEM__FRESH_OUT_OF_RESET, 1);
    fake_poke(c, VL6180X_SYSRANGE__MAX_CONVERGENCE_TIME, 0x31); /* reset value: 49 ms */
    fake_poke(c, VL6180X_READOUT__AVERAGING_SAMPLE_PERIOD, 0x30);
    fake_poke(c, VL6180X_I2C_SLAVE__DEVICE_ADDRESS, VL6180X_DEFAULT_ADDRESS);
    fake_poke(c, VL6180X_RESULT__RANGE_STATUS, 0x01); /* device ready */
    c->address = VL6180X_DEFAULT_ADDRESS;
    c->booted = 0;
    c->measuring = 0;
    c->mandatory_known = 0;
    c->vhv_running = 0;
}

static void set_enable(void *ctx, uint8_t sensor, uint8_t enable)
{
    fake_bus_t *bus = ctx;
    if (sensor >= bus->n_chips)
        return;
    fake_vl6180x_t *c = &bus->chips[sensor];
    if (enable && !c->enabled)
        c->enabled_at_us = bus->now_us;
    if (!enable)
        chip_reset(c);
    c->enabled = enable;
    bus->wake_us = bus->now_us; /* a boot may be pending: the next advance looks */
}

static void finish_measurements(fake_bus_t *bus)
{
    for (uint8_t i = 0; i < bus->n_chips; i++) {
        fake_vl6180x_t *c = &bus->chips[i];
        if (!c->measuring || (int32_t)(bus->now_us - c->done_at_us) < 0)
            continue;
        c->measuring = 0;
        uint8_t err;
        if (c->faulty_laser)
            err = VL6180X_RANGE_VCSEL_CONTINUITY;
        else if (!fake_has_mandatory_settings(c))
            err = VL6180X_RANGE_RAW_UNDERFLOW;
        else if (c->target_present)
            err = VL6180X_RANGE_NO_ERROR;
        else
            err = VL6180X_RANGE_MAX_CONVERGENCE;
        set_result(c, VL6180X_RESULT__RANGE_STATUS, (uint8_t)((err << 4) | 1u));
        set_result(c, VL6180X_RESULT__RANGE_VAL, err == VL6180X_RANGE_NO_ERROR ? c->target_mm : 255);
        /* Return rate falls with the square of the distance, about 10 Mcps at 100 mm for a
         * white target (9.7 fixed point, saturating at the register's 16 bits). */
        uint32_t rate = 0;
        if (err == VL6180X_RANGE_NO_ERROR) {
            uint32_t d = c->target_mm ? c->target_mm : 1u;
            rate = 1280u * 10000u / (d * d);
            if (rate > 0xFFFFu)
                rate = 0xFFFFu;
        }
        set_result(c, VL6180X_RESULT__RANGE_RETURN_RATE, (uint8_t)(rate >> 8));
        set_result(c, VL6180X_RESULT__RANGE_RETURN_RATE + 1, (uint8_t)rate);
        uint8_t cfg = fake_reg(c, VL6180X_SYSTEM__INTERRUPT_CONFIG_GPIO) & VL6180X_INT_RANGE_MASK;
        uint8_t st = fake_reg(c, VL6180X_RESULT__INTERRUPT_STATUS_GPIO);
        if (cfg == VL6180X_INT_RANGE_NEW_SAMPLE)
            set_result(c, VL6180X_RESULT__INTERRUPT_STATUS_GPIO,
                      (uint8_t)((st & ~VL6180X_INT_RANGE_MASK) | VL6180X_INT_RANGE_NEW_SAMPLE));
    }
}

/* The soonest time a chip's state can change by itself, from now: a VHV calibration's or a
 * measurement's end; now while a chip is enabled but not booted (dead, it may come back at
 * any time through its flag), and now + 2^30 us when nothing is pending. */
static uint32_t next_wake(const fake_bus_t *bus)
{
    uint32_t now = bus->now_us, wake = now + (1u << 30);
    for (uint8_t i = 0; i < bus->n_chips; i++) {
        const fake_vl6180x_t *c = &bus->chips[i];
        if (c->enabled && !c->booted)
            return now;
        if (c->vhv_running && (int32_t)(c->vhv_until_us - wake) < 0)
            wake = c->vhv_until_us;
        if (c->measuring && (int32_t)(c->done_at_us - wake) < 0)
            wake = c->done_at_us;
    }
    return wake;
}

void fake_bus_advance(fake_bus_t *bus, uint32_t us)
{
    bus->now_us += us;
    if ((int32_t)(bus->now_us - bus->wake_us) < 0)
        return; /* nothing can have finished: the scan below would change nothing */
    for (uint8_t i = 0; i < bus->n_chips; i++) {
        fake_vl6180x_t *c = &bus->chips[i];
        if (c->enabled && !c->booted && !c->dead && bus->now_us - c->enabled_at_us >= RNB_FAKE_BOOT_US)
            c->booted = 1;
        if (c->vhv_running && (int32_t)(bus->now_us - c->vhv_until_us) >= 0) {
            c->vhv_running = 0;
            /* the chip's own updates: no mandatory setting changes (set_result) */
            set_result(c, VL6180X_SYSRANGE__VHV_RECALIBRATE, 0);
            set_result(c, VL6180X_RESULT__RANGE_STATUS,
                       fake_reg(c, VL6180X_RESULT__RANGE_STATUS) | 1u); /* ready again */
        }
    }
    finish_measurements(bus);
    bus->wake_us = next_wake(bus);
}

uint32_t fake_measurement_us(const fake_vl6180x_t *c)
{
    uint32_t max_convergence_us = (uint32_t)fake_reg(c, VL6180X_SYSRANGE__MAX_CONVERGENCE_TIME) * 1000u;
    uint32_t convergence_us = c->target_present && c->convergence_us < max_convergence_us
                                  ? c->convergence_us
                                  : max_convergence_us;
    uint32_t averaging_ns = CHIP_AVERAGING_BASE_NS +
                            (uint32_t)fake_reg(c, VL6180X_READOUT__AVERAGING_SAMPLE_PERIOD) *
                                CHIP_AVERAGING_STEP_NS;
    return CHIP_PRECAL_US + convergence_us + (averaging_ns + 999u) / 1000u;
}

static void register_written(fake_bus_t *bus, fake_vl6180x_t *c, uint16_t reg, uint8_t v)
{
    fake_reg_t *r = slot(c, reg, 1);
    if (!r)
        return; /* table full: the test's chip model is too small, which a check will show */
    if (!r->written) {
        r->written = 1;
        c->mandatory_known = 0;
    }
    switch (reg) {
    case VL6180X_IDENTIFICATION__MODEL_ID:
        return; /* read-only */
    case VL6180X_SYSTEM__INTERRUPT_CLEAR:
        if (v & 0x01u)
            set_result(c, VL6180X_RESULT__INTERRUPT_STATUS_GPIO,
                       fake_reg(c, VL6180X_RESULT__INTERRUPT_STATUS_GPIO) & (uint8_t)~VL6180X_INT_RANGE_MASK);
        return;
    case VL6180X_SYSRANGE__VHV_RECALIBRATE:
        if (v & 0x01u) {
            r->value = 0x03u; /* trigger held, vhv_status set, until the firmware is done */
            c->vhv_until_us = bus->now_us + CHIP_VHV_US;
            c->vhv_running = 1;
            bus->wake_us = bus->now_us;
            set_result(c, VL6180X_RESULT__RANGE_STATUS,
                       fake_reg(c, VL6180X_RESULT__RANGE_STATUS) & (uint8_t)~1u);
        }
        return;
    case VL6180X_SYSRANGE__START:
        if (c->vhv_running) {
            c->starts_lost++; /* not in STOP mode: the command is not accepted */
            return;
        }
        if ((v & 0x01u) && !c->measuring) {
            set_result(c, VL6180X_RESULT__RANGE_STATUS,
                       fake_reg(c, VL6180X_RESULT__RANGE_STATUS) & (uint8_t)~1u); /* busy */
            uint8_t k = (uint8_t)(c - bus->chips);
            const fake_vl6180x_t *left = &bus->chips[(k + 1u) % bus->n_chips];
            const fake_vl6180x_t *right = &bus->chips[(k + bus->n_chips - 1u) % bus->n_chips];
            if (bus->n_chips > 1 && (left->measuring || right->measuring))
                bus->neighbour_overlaps++;
            c->measuring = 1;
            c->done_at_us = bus->now_us + fake_measurement_us(c);
            bus->wake_us = bus->now_us;
            c->measurements++;
        }
        return;
    default:
        if (r->value != v)
            c->mandatory_known = 0;
        r->value = v;
        return;
    }
}

/* The chip that answers addr7; counts a conflict when more than one would. */
static fake_vl6180x_t *find_chip(fake_bus_t *bus, uint8_t addr7)
{
    fake_vl6180x_t *found = 0;
    for (uint8_t i = 0; i < bus->n_chips; i++) {
        fake_vl6180x_t *c = &bus->chips[i];
        if (c->address == addr7 && c->enabled && c->booted && !c->dead) { /* address first: it rules most out */
            if (found)
                bus->address_conflicts++;
            found = c;
        }
    }
    return found;
}

static int bus_write(void *ctx, uint8_t addr7, const uint8_t *data, uint16_t len)
{
    fake_bus_t *bus = ctx;
    bus->transactions++;
    fake_vl6180x_t *c = find_chip(bus, addr7);
    fake_bus_advance(bus, ((uint32_t)len + 1u) * BYTE_NS / 1000u);
    if (!c)
        return RNB_I2C_NACK;
    if (len < 2)
        return RNB_I2C_OK;
    uint16_t reg = (uint16_t)((data[0] << 8) | data[1]);
    for (uint16_t i = 2; i < len; i++)
        register_written(bus, c, (uint16_t)(reg + i - 2u), data[i]);
    if (reg == VL6180X_I2C_SLAVE__DEVICE_ADDRESS && len >= 3)
        c->address = data[2] & 0x7Fu;
    return RNB_I2C_OK;
}

static int bus_write_read(void *ctx, uint8_t addr7, const uint8_t *wdata, uint16_t wlen,
                          uint8_t *rdata, uint16_t rlen)
{
    fake_bus_t *bus = ctx;
    bus->transactions++;
    fake_vl6180x_t *c = find_chip(bus, addr7);
    fake_bus_advance(bus, ((uint32_t)wlen + rlen + 2u) * BYTE_NS / 1000u);
    if (!c || wlen != 2)
        return RNB_I2C_NACK;
    uint16_t reg = (uint16_t)((wdata[0] << 8) | wdata[1]);
    for (uint16_t i = 0; i < rlen; i++)
        rdata[i] = fake_reg(c, (uint16_t)(reg + i));
    return RNB_I2C_OK;
}

static void delay_us(void *ctx, uint32_t us)
{
    fake_bus_advance(ctx, us);
}

static uint32_t now_us(void *ctx)
{
    return ((fake_bus_t *)ctx)->now_us;
}

void fake_bus_init(fake_bus_t *bus, uint8_t n_chips)
{
    memset(bus, 0, sizeof *bus);
    bus->n_chips = n_chips;
    for (uint8_t i = 0; i < n_chips; i++) {
        chip_reset(&bus->chips[i]);
        /* Power-on with CE floating high would put all of them on 0x29: the board pulls CE
         * low, and so does the fake until the firmware releases a line. */
        bus->chips[i].enabled = 0;
        bus->chips[i].convergence_us = 1500;
    }
    bus->hw = (rnb_tof_hw_t){
        .bus = {.ctx = bus, .write = bus_write, .write_read = bus_write_read},
        .ctx = bus,
        .set_enable = set_enable,
        .delay_us = delay_us,
        .now_us = now_us,
    };
}

void fake_set_target(fake_bus_t *bus, uint8_t chip, uint8_t present, uint8_t range_mm)
{
    bus->chips[chip].target_present = present;
    bus->chips[chip].target_mm = range_mm;
}

static int check_mandatory_settings(const fake_vl6180x_t *c)
{
    /* Spot checks typed from the datasheet independently of the driver's table, so a wrong
     * value in that table fails the tests instead of agreeing with itself. 0x00E3/0x00E4 are ST's
     * API's SR03 tuning (VL6180x_RangeStaticInit, STSW-IMG003), not Pololu's 0x01/0x03. */
    static const struct {
        uint16_t reg;
        uint8_t value;
    } datasheet[] = {{0x0207, 0x01}, {0x0208, 0x01}, {0x0097, 0xFD}, {0x00E3, 0x00},
                     {0x00E4, 0x04}, {0x00DB, 0xCE},
                     {0x00DD, 0xF8}, {0x01B0, 0x17}, {0x01AC, 0x3E}, {0x0030, 0x00}};
    for (unsigned i = 0; i < sizeof datasheet / sizeof datasheet[0]; i++)
        if (!fake_was_written(c, datasheet[i].reg) || fake_reg(c, datasheet[i].reg) != datasheet[i].value)
            return 0;
    for (uint8_t i = 0; i < vl6180x_n_mandatory_settings; i++) {
        uint16_t r = vl6180x_mandatory_settings[i].reg;
        if (!fake_was_written(c, r) || fake_reg(c, r) != vl6180x_mandatory_settings[i].value)
            return 0;
    }
    return 1;
}


int fake_has_mandatory_settings(const fake_vl6180x_t *c)
{
    fake_vl6180x_t *m = (fake_vl6180x_t *)c; /* the answer is cached, the chip unchanged */
    if (!m->mandatory_known)
        m->mandatory_known = check_mandatory_settings(c) ? 1u : 2u;
    return m->mandatory_known == 1u;
}
