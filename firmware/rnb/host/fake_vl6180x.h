/*
 * A register-level fake of the VL6180X for the host tests, and a fake I2C bus carrying up to
 * eight of them with a simulated microsecond clock.
 *
 * What the chip does that the driver depends on, and the fake models:
 *   - in shutdown (CE low) it does not answer and loses its address; RNB_FAKE_BOOT_US after CE
 *     rises it answers at 0x29 with SYSTEM__FRESH_OUT_OF_RESET = 1;
 *   - 16-bit register index, auto-increment on multi-byte reads and writes;
 *   - I2C_SLAVE__DEVICE_ADDRESS moves it to a new 7-bit address after the write;
 *   - SYSRANGE__START = 1 starts a measurement that ends after pre-calibration + convergence +
 *     readout averaging, timed from the datasheet in the fake itself (fake_measurement_us, not
 *     the driver's bound); convergence is short for a target, max_convergence for empty space;
 *     RESULT__RANGE_STATUS bit 0 (device ready) is clear meanwhile;
 *   - SYSRANGE__VHV_RECALIBRATE = 1 runs a recalibration that clears the bit when done; a
 *     start written meanwhile is not accepted (counted in starts_lost);
 *   - without the mandatory private settings the result carries a range error (the real chip's
 *     behaviour is unspecified then: the fake makes it visible);
 *   - RESULT__INTERRUPT_STATUS_GPIO reports a new sample until SYSTEM__INTERRUPT_CLEAR.
 * The bus advances the clock by the wire time of every transaction at 400 kHz and records
 * address conflicts (two enabled chips answering at one address).
 */
#ifndef FAKE_VL6180X_H
#define FAKE_VL6180X_H

#include <stdint.h>

#include "rnb_tof.h"

/* The chip's 16-bit register space is sparse: the fake keeps the registers that were written
 * or that hold a reset/result value in a small table (the QEMU test image has 8 KB of RAM).
 * Registers never written read as 0. */
#define RNB_FAKE_REGS 72u
#define RNB_FAKE_HINTS 16u

typedef struct {
    uint16_t reg;
    uint8_t value;
    uint8_t written; /* written by the master since the last boot */
} fake_reg_t;
#define RNB_FAKE_BOOT_US 400u
#define RNB_FAKE_MAX_CHIPS 8u

typedef struct {
    fake_reg_t regs[RNB_FAKE_REGS];
    uint8_t n_regs;
    uint64_t held;          /* bit (reg % 64) set when the table may hold reg: a fast miss */
    uint8_t hint[RNB_FAKE_HINTS]; /* slot of the last register found per (reg % hints): a fast hit */
    uint16_t absent[RNB_FAKE_HINTS]; /* per (reg % hints): 1 + a register looked for and not held
                                      * (0: none), until it is added: a fast miss where `held`
                                      * cannot tell (the ranging loop reads unheld result bytes) */
    uint8_t enabled;        /* CE line */
    uint8_t booted;
    uint32_t enabled_at_us;
    uint8_t address;
    uint8_t dead;           /* never answers (broken wire, missing part) */
    uint8_t faulty_laser;   /* every measurement reports a VCSEL error */
    /* scene */
    uint8_t target_present;
    uint8_t target_mm;
    uint32_t convergence_us; /* for a target; empty space runs to max convergence */
    /* measurement */
    uint8_t measuring;
    uint32_t done_at_us;
    uint32_t measurements;
    /* fake_has_mandatory_settings' answer since the last change of a register by the master,
     * a boot or a test's poke: 0 not known, 1 yes, 2 no (the check reads ~100 registers) */
    uint8_t mandatory_known;
    uint8_t vhv_running;     /* SYSRANGE__VHV_RECALIBRATE in progress: starts are refused */
    uint32_t vhv_until_us;
    uint32_t starts_lost;    /* SYSRANGE__START written while the chip could not take it */
} fake_vl6180x_t;

typedef struct {
    fake_vl6180x_t chips[RNB_FAKE_MAX_CHIPS];
    uint8_t n_chips;
    uint32_t now_us;
    uint32_t transactions;
    uint32_t address_conflicts;
    uint32_t neighbour_overlaps; /* a chip started ranging while a neighbour was ranging */
    /* No chip's state can change before this time (its earliest boot, VHV or measurement end):
     * fake_bus_advance skips its scan of the chips until then. Whatever starts one sets it to
     * now; 0 after fake_bus_init, so the first advance scans. */
    uint32_t wake_us;
    rnb_tof_hw_t hw;
} fake_bus_t;

/* n chips, all alive, in shutdown, with empty space in front. */
void fake_bus_init(fake_bus_t *bus, uint8_t n_chips);
void fake_bus_advance(fake_bus_t *bus, uint32_t us);
void fake_set_target(fake_bus_t *bus, uint8_t chip, uint8_t present, uint8_t range_mm);
/* 1 when every mandatory private setting was written with its datasheet value. */
int fake_has_mandatory_settings(const fake_vl6180x_t *chip);
/* Register access by datasheet index (0 for registers the fake does not hold). */
uint8_t fake_reg(const fake_vl6180x_t *chip, uint16_t reg);
void fake_poke(fake_vl6180x_t *chip, uint16_t reg, uint8_t value);
int fake_was_written(const fake_vl6180x_t *chip, uint16_t reg);
void fake_forget_writes(fake_vl6180x_t *chip);
/* How long a measurement started now would take on this chip, from the datasheet. */
uint32_t fake_measurement_us(const fake_vl6180x_t *chip);

#endif /* FAKE_VL6180X_H */
