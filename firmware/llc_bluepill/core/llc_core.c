/* Portable core of the LLC board: see llc_core.h. */
#include "llc_core.h"

#include <math.h>
#include <string.h>

#include "llc_params.h"

static float absf(float v) { return v < 0.0f ? -v : v; }

uint32_t llc_uart_baud_hz(uint8_t code)
{
    static const uint32_t rates[] = {9600u, 19200u, 38400u, 57600u, 115200u};
    return code < sizeof rates / sizeof rates[0] ? rates[code] : 0u;
}

/* The UART bridge: a uart_tx write queues bytes and acknowledges received ones the moment it is
 * applied (by kobot_regfile_service in the main loop, or at STOP with immediate apply), so the
 * master can poll at its own pace. */
static void on_apply(void *ctx, const kobot_block_desc_t *block, const uint8_t *data)
{
    llc_core_t *c = ctx;
    if (block->offset != LLC_BLOCK_UART_TX_OFFSET) {
        return;
    }
    const llc_uart_tx_t *tx = (const llc_uart_tx_t *)(const void *)data;
    uint8_t queued = 0;
    for (uint8_t i = 0; i < tx->uart_tx_len; i++) {
        if (!kobot_fifo_push(&c->uart_tx, tx->uart_tx_data[i])) {
            break; /* the master sees uart_tx_free and must not send more than it */
        }
        queued++;
    }
    kobot_fifo_drop(&c->uart_rx, tx->uart_rx_consume);
    if (queued) {
        llc_port_uart_kick();
    }
}

static void on_timeout(void *ctx)
{
    ((llc_core_t *)ctx)->timeout_now = 1;
}

void llc_core_init(llc_core_t *c, const llc_boot_t *boot, const uint16_t encoder_raw[2])
{
    memset(c, 0, sizeof *c);
    kobot_regfile_init(&c->rf, &LLC_MAP, c->rf_storage, LLC_STATUS_STICKY_MASK);
    c->rf.on_apply = on_apply;
    c->rf.on_timeout = on_timeout;
    c->rf.ctx = c;
    for (unsigned i = 0; i < 2; i++) {
        encoder_init(&c->encoder[i], encoder_raw[i]);
        speed_pid_reset(&c->pid[i], 0.0f);
    }
    const uint8_t version[] = {LLC_FW_MAJOR, LLC_FW_MINOR, LLC_FW_PATCH, LLC_HW_REV};
    kobot_regfile_device_write(&c->rf, LLC_REG_FW_MAJOR, version, sizeof version);
    kobot_regfile_device_write(&c->rf, LLC_REG_RESET_CAUSE, &boot->reset_cause, 1);
    kobot_regfile_device_write(&c->rf, LLC_REG_CLOCK_SOURCE, &boot->clock_source, 1);
    if (boot->reset_cause == LLC_RESET_CAUSE_WATCHDOG) {
        c->status_events |= LLC_STATUS_WATCHDOG_RESET;
    }
    if (boot->reset_cause == LLC_RESET_CAUSE_BROWN_OUT) {
        c->status_events |= LLC_STATUS_BROWN_OUT;
    }
    if (boot->clock_source == LLC_CLOCK_SOURCE_HSI_PLL) {
        c->status_state |= LLC_STATUS_CLOCK_FALLBACK;
    }
    c->active_mode = LLC_CONTROL_MODE_OFF;
    /* Publish the identity and reset values now: a master that asks before the first control
     * cycle sees this firmware's version, not the map's reset image. */
    kobot_regfile_tick(&c->rf, 0);
}

void llc_core_uart_received(llc_core_t *c, uint8_t byte)
{
    if (!kobot_fifo_push(&c->uart_rx, byte)) {
        if (c->uart_rx_dropped != 0xFFFFu) {
            c->uart_rx_dropped++;
        }
    }
}

speed_pid_gains_t llc_speed_gains(const llc_config_t *cfg, unsigned side)
{
    return (speed_pid_gains_t){
        .kp = cfg->pid_kp[side],
        .ki = cfg->pid_ki[side],
        .kd = cfg->pid_kd[side],
        .ff = cfg->feedforward[side],
        .pwm_limit = cfg->pwm_limit * LLC_REG_PWM_LIMIT_SCALE,
        .integral_limit = cfg->integral_limit * LLC_REG_INTEGRAL_LIMIT_SCALE,
        .accel_limit_m_s2 = cfg->accel_limit * LLC_REG_ACCEL_LIMIT_SCALE,
    };
}

/* Speed for one side of a position move: the commanded magnitude, but no faster than lets the
 * track stop at the goal decelerating at half the ramp limit (the loop lags the profile; the
 * margin keeps the overshoot to a count or two). A side is done once the goal is passed or
 * would be passed within the next cycle at the speed it is going. */
static float move_speed(llc_core_t *c, const llc_command_t *cmd, unsigned side, float accel)
{
    int64_t remaining = c->move_goal[side] - c->encoder[side].counts;
    int32_t target = cmd->move_target_counts[side];
    float distance_m = (float)remaining * LLC_M_PER_COUNT;
    float next_cycle_m = c->speed_m_s[side] * LLC_CONTROL_DT_S;
    if (c->move_side_done[side] || remaining == 0 || (remaining > 0) != (target > 0) ||
        (remaining > 0 ? next_cycle_m >= distance_m : next_cycle_m <= distance_m)) {
        c->move_side_done[side] = 1;
        return 0.0f;
    }
    float speed = absf(cmd->wheel_speed_setpoint[side] * LLC_REG_WHEEL_SPEED_SETPOINT_SCALE);
    float stoppable = sqrtf(accel * absf(distance_m));
    if (speed > stoppable) {
        speed = stoppable;
    }
    if (speed < LLC_MOVE_CRAWL_M_S) {
        speed = LLC_MOVE_CRAWL_M_S;
    }
    return remaining > 0 ? speed : -speed;
}

static void run_mode(llc_core_t *c, const llc_command_t *cmd, const llc_config_t *cfg,
                     llc_outputs_t *out)
{
    uint8_t mode = cmd->control_mode;
    if (mode != c->active_mode) {
        for (unsigned i = 0; i < 2; i++) {
            speed_pid_reset(&c->pid[i], c->speed_m_s[i]);
        }
        c->move_active = 0;
        c->active_mode = mode;
    }
    out->bridge = LLC_BRIDGE_ACTIVE;
    out->duty[0] = out->duty[1] = 0.0f;

    switch (mode) {
    case LLC_CONTROL_MODE_VELOCITY:
        for (unsigned i = 0; i < 2; i++) {
            speed_pid_gains_t g = llc_speed_gains(cfg, i);
            float target = cmd->wheel_speed_setpoint[i] * LLC_REG_WHEEL_SPEED_SETPOINT_SCALE;
            out->duty[i] = speed_pid_step(&c->pid[i], &g, target, c->speed_m_s[i],
                                          LLC_CONTROL_DT_S);
        }
        break;
    case LLC_CONTROL_MODE_PWM:
        for (unsigned i = 0; i < 2; i++) {
            out->duty[i] = cmd->pwm_duty_setpoint[i] * LLC_REG_PWM_DUTY_SETPOINT_SCALE;
        }
        break;
    case LLC_CONTROL_MODE_POSITION:
        if (cmd->move_seq != c->move_seq_seen) {
            c->move_seq_seen = cmd->move_seq;
            c->move_active = 1;
            for (unsigned i = 0; i < 2; i++) {
                /* 64-bit: any int32 target from any position, without overflow */
                c->move_goal[i] = (int64_t)c->encoder[i].counts + cmd->move_target_counts[i];
                c->move_side_done[i] = 0;
                speed_pid_reset(&c->pid[i], c->speed_m_s[i]);
            }
        }
        if (c->move_active) {
            for (unsigned i = 0; i < 2; i++) {
                speed_pid_gains_t g = llc_speed_gains(cfg, i);
                float target = move_speed(c, cmd, i, g.accel_limit_m_s2);
                out->duty[i] = c->move_side_done[i]
                                   ? 0.0f
                                   : speed_pid_step(&c->pid[i], &g, target, c->speed_m_s[i],
                                                    LLC_CONTROL_DT_S);
            }
            if (c->move_side_done[0] && c->move_side_done[1]) {
                c->move_active = 0;
                c->move_done_seq = c->move_seq_seen;
            }
        }
        break;
    case LLC_CONTROL_MODE_BRAKE:
        break;
    default: /* off, and anything the register file would never let through */
        out->bridge = LLC_BRIDGE_COAST;
        break;
    }
}

static void check_encoders(llc_core_t *c, const llc_outputs_t *out, const int32_t moved[2])
{
    for (unsigned i = 0; i < 2; i++) {
        bool driven = out->bridge == LLC_BRIDGE_ACTIVE && absf(out->duty[i]) >= LLC_FAULT_DUTY;
        if (driven && moved[i] == 0) {
            if (++c->fault_cycles[i] >= LLC_FAULT_CYCLES) {
                c->status_events |= LLC_STATUS_ENCODER_FAULT;
                c->fault_cycles[i] = 0;
            }
        } else {
            c->fault_cycles[i] = 0;
        }
    }
}

static int16_t to_raw_i16(float value, float scale)
{
    float raw = value / scale;
    raw = raw > 32767.0f ? 32767.0f : (raw < -32768.0f ? -32768.0f : raw);
    return (int16_t)lrintf(raw);
}

/* The telemetry block's values of this cycle: uptime, encoders, wheel speeds, the duty driven,
 * the floor sensors (averaged over the DMA scans, then scaled by the calibration), mode and
 * move sequence. */
static void fill_telemetry(const llc_core_t *c, const llc_inputs_t *in, const llc_outputs_t *out,
                           const llc_config_t *cfg, const llc_floor_calibration_t *cal,
                           llc_telemetry_t *tm)
{
    tm->uptime = c->uptime_ms;
    for (unsigned i = 0; i < 2; i++) {
        tm->encoder_counts[i] = c->encoder[i].counts;
        tm->wheel_speed[i] = to_raw_i16(c->speed_m_s[i], LLC_REG_WHEEL_SPEED_SCALE);
        tm->pwm_duty[i] = to_raw_i16(out->bridge == LLC_BRIDGE_ACTIVE ? out->duty[i] : 0.0f,
                                     LLC_REG_PWM_DUTY_SCALE);
    }
    uint16_t floor_raw[FLOOR_SENSORS] = {0};
    if (in->floor_scans != NULL && in->floor_n_scans > 0u) {
        floor_average(in->floor_scans, in->floor_n_scans, in->floor_next_scan, cfg->floor_average,
                      floor_raw);
    }
    memcpy(tm->floor_raw, floor_raw, sizeof floor_raw);
    for (unsigned s = 0; s < FLOOR_SENSORS; s++) {
        tm->floor_intensity[s] = floor_intensity(floor_raw[s], cal->floor_black[s],
                                                 cal->floor_white[s]);
    }
    tm->active_mode = c->active_mode;
    tm->move_done_seq = c->move_done_seq;
}

/* The status bits this cycle holds (move active) and the events it saw (a new I2C bus error). */
static uint16_t update_status_state(llc_core_t *c, const llc_inputs_t *in)
{
    if (in->i2c_bus_errors != c->last_bus_errors) {
        c->status_events |= LLC_STATUS_BUS_ERROR;
        c->last_bus_errors = in->i2c_bus_errors;
    }
    uint16_t state = c->status_state & (uint16_t)~LLC_STATUS_MOVE_ACTIVE;
    if (c->move_active) {
        state |= LLC_STATUS_MOVE_ACTIVE;
    }
    c->status_state = state;
    return state;
}

/* Telemetry, status and the error counters into the register file. */
static void publish_telemetry(llc_core_t *c, const llc_inputs_t *in, const llc_telemetry_t *tm,
                              uint16_t state, uint16_t dropped)
{
    /* Bytes of the telemetry block from uptime to floor_intensity, then mode and move seq: seq
     * and status belong to the register file. */
    kobot_regfile_device_write(&c->rf, LLC_REG_UPTIME, &tm->uptime,
                               LLC_REG_STATUS - LLC_REG_UPTIME);
    kobot_regfile_device_write(&c->rf, LLC_REG_ACTIVE_MODE, &tm->active_mode, 2);
    kobot_regfile_set_status(&c->rf, LLC_STATUS_CLOCK_FALLBACK | LLC_STATUS_MOVE_ACTIVE, false);
    kobot_regfile_set_status(&c->rf, (uint16_t)(state | c->status_events), true);
    if (dropped != c->last_uart_dropped) {
        kobot_regfile_set_status(&c->rf, LLC_STATUS_UART_OVERFLOW, true);
        c->last_uart_dropped = dropped;
    }
    c->status_events = 0;
    uint16_t counters[2] = {in->i2c_bus_errors, in->i2c_resets};
    kobot_regfile_device_write(&c->rf, LLC_REG_ERR_BUS, counters, sizeof counters);
}

/* The UART bridge's receive block: what waits in the receive FIFO (its first bytes), the room
 * in the transmit FIFO and the bytes dropped so far. */
static void publish_uart_rx(llc_core_t *c, uint16_t dropped)
{
    llc_uart_rx_t rx;
    memset(&rx, 0, sizeof rx);
    uint16_t available = kobot_fifo_count(&c->uart_rx);
    rx.uart_rx_available = (uint8_t)(available > 255u ? 255u : available);
    rx.uart_rx_len = (uint8_t)(available > LLC_REG_UART_RX_DATA_COUNT ? LLC_REG_UART_RX_DATA_COUNT
                                                                      : available);
    for (uint8_t i = 0; i < rx.uart_rx_len; i++) {
        rx.uart_rx_data[i] = kobot_fifo_peek(&c->uart_rx, i);
    }
    uint16_t free_tx = kobot_fifo_free(&c->uart_tx);
    rx.uart_tx_free = (uint8_t)(free_tx > 255u ? 255u : free_tx);
    rx.uart_rx_dropped = dropped;
    kobot_regfile_device_write(&c->rf, LLC_BLOCK_UART_RX_OFFSET, &rx, sizeof rx - 1u);
}

/* The command timed out in this cycle's tick: the command block is back at its reset values
 * (mode off), so stop now, not next cycle. */
static void stop_on_timeout(llc_core_t *c, llc_outputs_t *out)
{
    out->bridge = LLC_BRIDGE_COAST;
    out->duty[0] = out->duty[1] = 0.0f;
    c->active_mode = LLC_CONTROL_MODE_OFF;
    c->move_active = 0;
    for (unsigned i = 0; i < 2; i++) {
        speed_pid_reset(&c->pid[i], c->speed_m_s[i]);
    }
}

void llc_core_cycle(llc_core_t *c, const llc_inputs_t *in, llc_outputs_t *out)
{
    llc_command_t cmd;
    llc_config_t cfg;
    llc_floor_calibration_t cal;
    /* No masking: the board runs the register file with deferred apply, so the I2C interrupt
     * never touches the working image, and every publish goes into a copy no read can latch
     * until one store makes it current (kobot_regfile.h). Ports that apply in the interrupt
     * and are preemptible mask around their call of this function instead. */
    kobot_regfile_device_read(&c->rf, LLC_BLOCK_COMMAND_OFFSET, &cmd, sizeof cmd);
    kobot_regfile_device_read(&c->rf, LLC_BLOCK_CONFIG_OFFSET, &cfg, sizeof cfg);
    kobot_regfile_device_read(&c->rf, LLC_BLOCK_FLOOR_CALIBRATION_OFFSET, &cal, sizeof cal);

    c->uptime_ms += LLC_CONTROL_PERIOD_MS;
    int32_t moved[2];
    for (unsigned i = 0; i < 2; i++) {
        moved[i] = encoder_update(&c->encoder[i], in->encoder_raw[i]);
        c->speed_m_s[i] = encoder_speed_counts_s(&c->encoder[i], LLC_CONTROL_DT_S) * LLC_M_PER_COUNT;
    }
    run_mode(c, &cmd, &cfg, out);
    check_encoders(c, out, moved);
    out->uart_baud = llc_uart_baud_hz(cfg.uart_baud);

    llc_telemetry_t tm;
    fill_telemetry(c, in, out, &cfg, &cal, &tm);
    uint16_t state = update_status_state(c, in);
    uint16_t dropped = c->uart_rx_dropped; /* read once: the UART interrupt counts it */
    publish_telemetry(c, in, &tm, state, dropped);
    publish_uart_rx(c, dropped);

    c->timeout_now = 0;
    kobot_regfile_tick(&c->rf, LLC_CONTROL_PERIOD_MS);
    if (c->timeout_now) {
        stop_on_timeout(c, out);
    }
}
