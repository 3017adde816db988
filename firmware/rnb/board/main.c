/*
 * RnB board firmware: boots clocks and peripherals, addresses the sensor ring, hands the register
 * file to the I2C slave and runs the portable core from the main loop.
 *
 * Interrupt priorities: I2C1 slave (0: the Pi must never see long clock stretching) > capture
 * and emitter timers (1) > SysTick (1, from stm32f1_system). The register file runs with
 * deferred apply: the STOP interrupt only hands a write over, and the main loop applies it
 * (kobot_regfile_service) on every pass and inside the sensor ring's delays; the scan's
 * telemetry update and the publish then need no masking at all (kobot_regfile.h). The only
 * masked section left is the slave driver's 1 ms poll (a few register reads).
 *
 * Sleep: after a pass the loop sleeps (WFI) until the next interrupt when the core has nothing
 * due for longer than a SysTick period (rnb_app_quiet_us, sleep_if_quiet; README "Main loop").
 *
 * Watchdog: fed once per completed scan, after the register file was published, and once per
 * sensor brought up at boot (rnb_tof_boot), nowhere else (not in delays, not at the loop top):
 * a loop that spins without finishing scans, or a delay that never ends, is reset. The scan
 * period is at most 200 ms (sample_rate >= 5 Hz); the timeout is at least 500 ms at any LSI
 * frequency (stm32f1_iwdg_start: 500 ms at the 60 kHz maximum, 1 s at 30 kHz).
 */
#include <stdint.h>

#include "board.h"
#include "i2c_master.h"
#include "ir_io.h"
#include "pins.h"
#include "rnb_app.h"
#include "stm32f1_i2c_slave.h"
#include "stm32f1_system.h"

/* Longer than the slowest scan (200 ms at the 5 Hz minimum sample rate) plus a retry of a
 * faulted sensor (a few ms), and than the boot of one sensor (up to ~50 ms: the boot feeds the
 * watchdog after each). */
#define IWDG_TIMEOUT_MS 500u

static rnb_tof_t tof;
static rnb_app_t app;
static i2c_slave_t i2c;

static void slave_lock(void)
{
    nvic_disable_irq(IRQ_I2C1_EV);
    nvic_disable_irq(IRQ_I2C1_ER);
    KOBOT_DSB_ISB(); /* the disable takes effect before the next access */
}

static void slave_unlock(void)
{
    __asm volatile("" ::: "memory");
    nvic_enable_irq(IRQ_I2C1_EV, 0);
    nvic_enable_irq(IRQ_I2C1_ER, 0);
}

/* Applies a write the Pi finished (deferred apply): from the loop and from the ring's delays. */
static void service_bus(void)
{
    (void)kobot_regfile_service(&app.rf);
}

void I2C1_EV_IRQHandler(void);
void I2C1_EV_IRQHandler(void) { i2c_slave_event_irq(&i2c, stm32f1_millis()); }
void I2C1_ER_IRQHandler(void);
void I2C1_ER_IRQHandler(void) { i2c_slave_error_irq(&i2c, stm32f1_millis()); }

/* Nothing due before the next SysTick (the ring waits for its next poll or refresh, the IR side
 * for its next ID slot, no decoder mid-frame, no data frame queued): sleep until an interrupt.
 * The tick (1 ms) comes before anything due, so every action runs at the pass it ran at with a
 * spinning loop; edges, the Pi's transactions and the emitter's units wake the loop by
 * interrupt. The check runs with PRIMASK set: an interrupt that becomes pending after it still
 * ends the WFI (taken at irq_restore). */
static void sleep_if_quiet(void)
{
    if (rnb_app_quiet_us(&app, ir_io_now_us()) <= RNB_APP_SLEEP_MIN_US)
        return;
    uint32_t primask = irq_save();
    if (!ir_io_edges_queued() && !kobot_regfile_service_due(&app.rf))
        __asm volatile("wfi");
    irq_restore(primask);
}

/* The map's reset_cause enum follows stm32f1_system's order, so the cause passes as is. */
_Static_assert((int)RNB_RESET_CAUSE_UNKNOWN == (int)STM32F1_RESET_UNKNOWN &&
                   (int)RNB_RESET_CAUSE_POWER_ON == (int)STM32F1_RESET_POWER_ON &&
                   (int)RNB_RESET_CAUSE_PIN == (int)STM32F1_RESET_PIN &&
                   (int)RNB_RESET_CAUSE_WATCHDOG == (int)STM32F1_RESET_WATCHDOG &&
                   (int)RNB_RESET_CAUSE_SOFTWARE == (int)STM32F1_RESET_SOFTWARE &&
                   (int)RNB_RESET_CAUSE_BROWN_OUT == (int)STM32F1_RESET_BROWN_OUT,
               "reset cause codes");

int main(void)
{
    stm32f1_reset_cause_t cause = stm32f1_reset_cause();
    stm32f1_clocks_t clocks;
    stm32f1_clock_init(&clocks);
    stm32f1_iwdg_start(IWDG_TIMEOUT_MS);
    stm32f1_systick_init(clocks.sysclk_hz);
    stm32f1_pvd_init();

    board_gpio_init();
    ir_io_init(clocks.apb1_timer_hz, clocks.apb2_hz);
    i2c_master_init(clocks.apb1_hz);

    const vl6180x_timing_t timing = {RNB_TOF_DEFAULT_CONVERGENCE_MS, RNB_TOF_DEFAULT_AVERAGING};
    rnb_tof_boot(&tof, board_tof_hw(), &timing);
    uint32_t now_us = ir_io_now_us();
    rnb_app_init(&app, &tof, (uint8_t)cause, now_us);
    kobot_regfile_tick(&app.rf, 0); /* identity and reset values published before the Pi asks */
    kobot_regfile_defer_apply(&app.rf);
    board_set_idle_hook(service_bus);

    i2c_slave_start_i2c1(&i2c, RNB_I2C_ADDRESS, clocks.apb1_hz, &app.rf, stm32f1_delay_us);

    uint32_t last_tick_us = now_us;
    uint32_t last_poll_ms = stm32f1_millis();
    for (;;) {
        service_bus();
        ir_edge_t e;
        while (ir_io_next_edge(&e))
            rnb_app_ir_edge(&app, e.sector, e.t_us, e.mark);
        now_us = ir_io_now_us();
        switch (rnb_app_ir_poll(&app, now_us)) {
        case RNB_APP_IR_BURST:
            ir_io_emit(app.burst_us, app.burst_len);
            break;
        case RNB_APP_IR_DATA: {
            uint8_t n;
            const uint8_t *f = rnb_app_data_frame(&app, &n);
            ir_io_emit_frame(f, n);
            break;
        }
        case RNB_APP_IR_ABORT:
            ir_io_abort();
            break;
        default:
            break;
        }

        if (rnb_tof_step(&tof)) {
            now_us = ir_io_now_us();
            uint32_t ms = (now_us - last_tick_us) / 1000u;
            last_tick_us += ms * 1000u;
            service_bus();
            rnb_app_scan_done(&app, now_us);
            rnb_app_set_bus_health(&app,
                                   (uint32_t)i2c.counters.bus_errors + i2c.counters.arbitration_lost +
                                       i2c.counters.overruns + i2c.counters.timeouts,
                                   i2c.counters.peripheral_resets);
            rnb_app_tick(&app, ms);
            board_led((app.tof->cycles & 0x10u) != 0); /* blinks at scan rate / 32 */
            stm32f1_iwdg_feed(); /* a whole scan measured, published and its heartbeat checked */
        }

        uint32_t ms_now = stm32f1_millis();
        if (ms_now != last_poll_ms) {
            last_poll_ms = ms_now;
            slave_lock();
            (void)i2c_slave_poll(&i2c, ms_now);
            slave_unlock();
        }

        sleep_if_quiet();
    }
}
