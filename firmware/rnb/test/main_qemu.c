/*
 * Entry point of the core tests as a Cortex-M3 image under QEMU (netduino2: an STM32F205 Cortex-M3 at the F1 addresses, 32 KB of RAM used): output and
 * exit status through ARM semihosting (firmware/common/cm3_semihost.h), so qemu-system-arm exits
 * with the result. With the command line "cycles" (make cycles: qemu -icount shift=0 -append
 * cycles) it measures instead, in instructions, the sections that used to run with the I2C slave
 * masked or inside its interrupt, as the board ran them before and as it runs them now.
 */
#include <string.h>

#include "cm3_semihost.h"
#include "kobot_crc.h"
#include "rnb_check.h"
#include "rnb_sim.h"
#include "stm32f1_regs.h"

void rnb_port_print(const char *s)
{
    semihost_print(s);
}

/* ------------------------------------------------------------------ cycle counting */

static uint32_t ticks_per_kinsn;

static uint32_t elapsed(uint32_t start)
{
    return (start - SYSTICK->VAL) & 0xFFFFFFu;
}

/* Under -icount shift=0 every instruction is one virtual nanosecond; SysTick measures it, and
 * a loop of known length (two instructions per iteration) gives the ratio. */
static void calibrate(void)
{
    SYSTICK->LOAD = 0xFFFFFFu;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_CTRL_CLKSOURCE | SYSTICK_CTRL_ENABLE;
    const uint32_t iterations = 200000u;
    uint32_t start = SYSTICK->VAL;
    register uint32_t n __asm("r3") = iterations;
    __asm volatile("1: subs %0, #1\n bne 1b" : "+r"(n));
    ticks_per_kinsn = (uint32_t)(((uint64_t)elapsed(start) * 1000u + iterations) / (2u * iterations));
}

static void report(const char *what, uint32_t ticks)
{
    rnb_print(what);
    rnb_print(": ");
    rnb_print_int((int32_t)(ticks_per_kinsn ? ((uint64_t)ticks * 1000u) / ticks_per_kinsn : 0u));
    rnb_print(" instructions\n");
}

static void write_config(rnb_sim_t *w, uint8_t rate_hz, uint8_t robot_id)
{
    uint8_t cfg[RNB_BLOCK_CONFIG_SIZE];
    kobot_regfile_device_read(&w->app.rf, RNB_BLOCK_CONFIG_OFFSET, cfg, sizeof cfg);
    rnb_config_t *c = (rnb_config_t *)(void *)cfg;
    c->sample_rate = rate_hz;
    c->robot_id = robot_id;
    rnb_sim_master_write(w, RNB_BLOCK_CONFIG_OFFSET, cfg, sizeof cfg);
}

/* The scan's update as board/main.c runs it once per scan: sector update, bus health, tick. */
static uint32_t timed_scan_update(rnb_sim_t *w, uint32_t t_us)
{
    uint32_t start = SYSTICK->VAL;
    rnb_app_scan_done(&w->app, t_us);
    rnb_app_set_bus_health(&w->app, 0, 0);
    rnb_app_tick(&w->app, 20);
    return elapsed(start);
}

static void measure(void)
{
    rnb_sim_t *w = &rnb_test_world;
    rnb_sim_init(w, 0, 1);
    for (uint8_t k = 0; k < RNB_N_SECTORS; k++)
        rnb_sim_set_target(w, k, 1, (uint8_t)(60 + 10 * k));
    rnb_sim_hear(w, 2, 7, 0);
    (void)rnb_sim_run_us(w, 300000u);
    uint32_t worst = 0, with_config = 0;
    for (unsigned i = 0; i < 20; i++) {
        uint32_t t = timed_scan_update(w, w->bus.now_us + i * 20000u);
        worst = t > worst ? t : worst;
    }
    write_config(w, 40, 3); /* applied by the tick: sectors and ring reconfigured */
    with_config = timed_scan_update(w, w->bus.now_us + 500000u);
    report("scan update (sectors, telemetry, publish), worst of 20", worst);
    report("scan update applying a changed config", with_config);
    rnb_print("  before: all of it ran with the I2C slave masked; now: nothing masked "
              "(deferred apply)\n");

    /* The config block's STOP: applied in the interrupt before, handed over now. */
    uint8_t cfg[RNB_BLOCK_CONFIG_SIZE];
    kobot_regfile_t *rf = &w->app.rf;
    kobot_regfile_device_read(rf, RNB_BLOCK_CONFIG_OFFSET, cfg, sizeof cfg);
    kobot_block_seal(RNB_I2C_ADDRESS, RNB_BLOCK_CONFIG_OFFSET, cfg, sizeof cfg);
    for (int deferred = 0; deferred <= 1; deferred++) {
        if (deferred)
            kobot_regfile_defer_apply(rf);
        kobot_regfile_start_write(rf);
        kobot_regfile_rx(rf, RNB_BLOCK_CONFIG_OFFSET);
        for (unsigned i = 0; i < sizeof cfg; i++)
            kobot_regfile_rx(rf, cfg[i]);
        uint32_t start = SYSTICK->VAL;
        kobot_regfile_stop(rf);
        uint32_t stop = elapsed(start);
        start = SYSTICK->VAL;
        kobot_regfile_service(rf);
        uint32_t service = elapsed(start);
        if (!deferred) {
            report("STOP of a config write, applied in the interrupt (before)", stop);
        } else {
            report("STOP of a config write, handed over (now)", stop);
            report("  applied by the main loop, unmasked", service);
        }
    }
}

static int wants_cycles(void)
{
    static char cmdline[96];
    if (semihost_cmdline(cmdline, sizeof cmdline) != 0)
        return 0;
    return strstr(cmdline, "cycles") != NULL;
}

int main(void)
{
    if (wants_cycles()) {
        calibrate();
        measure();
        semihost_exit(0);
    }
    semihost_exit(rnb_run_all());
}
