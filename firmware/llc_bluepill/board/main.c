/*
 * LLC board firmware: boots the clocks and peripherals, hands the register file to the I2C
 * slave, and runs the portable core every 20 ms from the main loop. Interrupt priorities:
 * I2C1 (0, never waits: the master must not see long clock stretching) > SysTick (1) >
 * USART1/2 (2). The register file runs with deferred apply: the STOP interrupt hands a finished
 * write over (a pointer swap) and the main loop applies it (kobot_regfile_service) as soon as
 * it wakes, so no interrupt checks a block and the control cycle masks nothing. The only masked
 * section is the slave driver's 1 ms poll (a few register reads).
 */
#include <stdint.h>

#include "board.h"
#include "llc_core.h"
#include "llc_params.h"
#include "pins.h"
#include "stm32f1_i2c_slave.h"
#include "stm32f1_system.h"
#include "stm32f1_usart.h"

#define IWDG_TIMEOUT_MS 200u /* ten control cycles, at the fastest LSI (300 ms at 40 kHz) */
#define LOG_PERIOD_MS 1000u

static llc_core_t core;
static i2c_slave_t i2c;
static kobot_fifo_t log_tx;
static stm32f1_usart_t log_uart = {.regs = USART1, .tx = &log_tx};
static stm32f1_usart_t bridge_uart = {.regs = USART2, .tx = &core.uart_tx};

void llc_port_lock(void)
{
    nvic_disable_irq(IRQ_I2C1_EV);
    nvic_disable_irq(IRQ_I2C1_ER);
    KOBOT_DSB_ISB(); /* the disable takes effect before the next access */
}

void llc_port_unlock(void)
{
    __asm volatile("" ::: "memory");
    nvic_enable_irq(IRQ_I2C1_EV, 0);
    nvic_enable_irq(IRQ_I2C1_ER, 0);
}

void llc_port_uart_kick(void)
{
    stm32f1_usart_kick(&bridge_uart);
}

/* Before the control loop starts, a log line may wait (this long at most) for the UART to make
 * room: the boot banner is longer than the log FIFO (85 bytes when the crystal failed) and its
 * end would be dropped. In the loop a full log drops, it never blocks the control cycle. */
static uint32_t log_wait_ms = 20u;

static void log_str(const char *s)
{
    uint32_t give_up = stm32f1_millis() + log_wait_ms;
    while (*s) {
        if (kobot_fifo_push(&log_tx, (uint8_t)*s)) {
            s++;
            continue;
        }
        stm32f1_usart_kick(&log_uart);
        if (log_wait_ms == 0u || (int32_t)(stm32f1_millis() - give_up) >= 0) {
            break;
        }
    }
    stm32f1_usart_kick(&log_uart);
}

static void log_u32(uint32_t v)
{
    char buf[11];
    unsigned i = sizeof buf - 1u;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v && i);
    log_str(&buf[i]);
}

static void log_kv(const char *key, uint32_t value)
{
    log_str(key);
    log_u32(value);
}

static void bridge_received(void *ctx, uint8_t byte)
{
    llc_core_uart_received(ctx, byte);
}

void I2C1_EV_IRQHandler(void);
void I2C1_EV_IRQHandler(void) { i2c_slave_event_irq(&i2c, stm32f1_millis()); }
void I2C1_ER_IRQHandler(void);
void I2C1_ER_IRQHandler(void) { i2c_slave_error_irq(&i2c, stm32f1_millis()); }
void USART1_IRQHandler(void);
void USART1_IRQHandler(void) { stm32f1_usart_irq(&log_uart); }
void USART2_IRQHandler(void);
void USART2_IRQHandler(void) { stm32f1_usart_irq(&bridge_uart); }

static const uint8_t reset_cause_code[] = {
    [STM32F1_RESET_UNKNOWN] = LLC_RESET_CAUSE_UNKNOWN,
    [STM32F1_RESET_POWER_ON] = LLC_RESET_CAUSE_POWER_ON,
    [STM32F1_RESET_PIN] = LLC_RESET_CAUSE_PIN,
    [STM32F1_RESET_WATCHDOG] = LLC_RESET_CAUSE_WATCHDOG,
    [STM32F1_RESET_SOFTWARE] = LLC_RESET_CAUSE_SOFTWARE,
    [STM32F1_RESET_BROWN_OUT] = LLC_RESET_CAUSE_BROWN_OUT,
};

/* Clocks, watchdog, the motor, encoder and floor peripherals (motors stopped), then the core
 * from the encoders' first reading; the boot's reset cause and clock source go to the core. */
static llc_boot_t boot_board(stm32f1_clocks_t *clocks)
{
    stm32f1_reset_cause_t cause = stm32f1_boot(clocks, IWDG_TIMEOUT_MS);

    board_gpio_init();
    board_motors_init(clocks);
    float stop[2] = {0.0f, 0.0f};
    board_motors_apply(1, stop);
    board_encoders_init();
    board_floor_init();

    uint16_t raw[2];
    board_encoders_read(raw);
    llc_boot_t boot = {
        .reset_cause = reset_cause_code[cause],
        .clock_source = clocks->hse_failed ? LLC_CLOCK_SOURCE_HSI_PLL : LLC_CLOCK_SOURCE_HSE_PLL,
    };
    llc_core_init(&core, &boot, raw);
    kobot_regfile_defer_apply(&core.rf);
    return boot;
}

/* The log UART (USART1, 115 200 baud) and the bridge UART (USART2) at its boot rate. */
static void start_uarts(const stm32f1_clocks_t *clocks, uint32_t bridge_baud)
{
    RCC->APB2ENR |= RCC_APB2ENR_USART1EN;
    RCC->APB1ENR |= RCC_APB1_USART2;
    stm32f1_usart_init(&log_uart, clocks->apb2_hz, 115200u);
    bridge_uart.on_rx = bridge_received;
    bridge_uart.ctx = &core;
    stm32f1_usart_init(&bridge_uart, clocks->apb1_hz, bridge_baud);
    nvic_enable_irq(IRQ_USART1, 2);
    nvic_enable_irq(IRQ_USART2, 2);
}

static void log_banner(const llc_boot_t *boot, const stm32f1_clocks_t *clocks)
{
    log_str("\r\nkobot llc ");
    log_kv("fw ", LLC_FW_MAJOR);
    log_kv(".", LLC_FW_MINOR);
    log_kv(".", LLC_FW_PATCH);
    log_kv(" reset_cause ", boot->reset_cause);
    log_kv(" sysclk_hz ", clocks->sysclk_hz);
    log_str(clocks->hse_failed ? " HSE FAILED: on HSI\r\n" : "\r\n");
}

/* The I2C slave driver's poll, once per millisecond, with the I2C interrupts masked. */
static void poll_i2c(uint32_t now)
{
    llc_port_lock();
    int reset = i2c_slave_poll(&i2c, now);
    llc_port_unlock();
    if (reset) {
        log_kv("i2c reset ", i2c.counters.peripheral_resets);
        log_str("\r\n");
    }
}

/* One control cycle: the sensors in, the core, the motors and the bridge UART's rate out, and
 * the watchdog fed. */
static void control_cycle(const stm32f1_clocks_t *clocks, uint32_t *bridge_baud)
{
    llc_inputs_t in = {
        .floor_scans = board_floor_scans,
        .floor_n_scans = FLOOR_DMA_SCANS,
        .floor_next_scan = board_floor_next_scan(),
        .i2c_bus_errors = (uint16_t)(i2c.counters.bus_errors + i2c.counters.arbitration_lost +
                                     i2c.counters.overruns + i2c.counters.timeouts),
        .i2c_resets = i2c.counters.peripheral_resets,
    };
    board_encoders_read(in.encoder_raw);
    llc_outputs_t out;
    llc_core_cycle(&core, &in, &out);
    board_motors_apply(out.bridge == LLC_BRIDGE_COAST, out.duty);
    if (out.uart_baud != 0u && out.uart_baud != *bridge_baud) {
        *bridge_baud = out.uart_baud;
        stm32f1_usart_set_baud(&bridge_uart, clocks->apb1_hz, *bridge_baud);
    }
    if (kobot_fifo_count(&core.uart_tx)) {
        stm32f1_usart_kick(&bridge_uart); /* covers a kick lost to the TXEIE race */
    }
    stm32f1_iwdg_feed();
}

/* The once-a-second log line and the LED's heartbeat blink (the loop runs). */
static void log_status(void)
{
    const uint8_t *img = kobot_regfile_published(&core.rf);
    log_kv("seq ", kobot_get_u32(img + LLC_REG_SEQ));
    log_kv(" status ", kobot_get_u16(img + LLC_REG_STATUS));
    log_kv(" mode ", img[LLC_REG_ACTIVE_MODE]);
    log_kv(" err_bus ", kobot_get_u16(img + LLC_REG_ERR_BUS));
    log_str("\r\n");
    PIN_LED_PORT->ODR ^= 1u << PIN_LED;
}

/* SysTick wakes the loop every millisecond, an I2C STOP with a write to apply at once. The check
 * runs with PRIMASK set: an interrupt that becomes pending after it still ends the WFI (taken at
 * cpsie), so a handed-over write never waits for the tick. */
static void sleep_until_woken(void)
{
    uint32_t primask = irq_save();
    if (!kobot_regfile_service_due(&core.rf)) {
        __asm volatile("wfi");
    }
    irq_restore(primask);
}

int main(void)
{
    stm32f1_clocks_t clocks;
    llc_boot_t boot = boot_board(&clocks);
    uint32_t bridge_baud = llc_uart_baud_hz(LLC_UART_BAUD_B9600);
    start_uarts(&clocks, bridge_baud);
    i2c_slave_start_i2c1(&i2c, LLC_I2C_ADDRESS, clocks.apb1_hz, &core.rf,
                         stm32f1_delay_us); /* PB6/PB7 */
    log_banner(&boot, &clocks);

    log_wait_ms = 0u; /* from here on the control loop never waits for the log */
    uint32_t next_cycle = stm32f1_millis() + LLC_CONTROL_PERIOD_MS;
    uint32_t next_log = stm32f1_millis() + LOG_PERIOD_MS;
    uint32_t last_poll = 0;
    for (;;) {
        (void)kobot_regfile_service(&core.rf); /* a write the Pi finished: check and apply */
        uint32_t now = stm32f1_millis();
        if (now != last_poll) {
            last_poll = now;
            poll_i2c(now);
        }
        if ((int32_t)(now - next_cycle) >= 0) {
            next_cycle += LLC_CONTROL_PERIOD_MS;
            control_cycle(&clocks, &bridge_baud);
        }
        if ((int32_t)(now - next_log) >= 0) {
            next_log += LOG_PERIOD_MS;
            log_status();
        }
        sleep_until_woken();
    }
}
