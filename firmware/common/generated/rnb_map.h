/*
 * Generated from protocol/rnb.toml by `kobot protocol generate`.
 * DO NOT EDIT: change the spec and regenerate (`make generate`).
 * Range-and-bearing board: 8 time-of-flight sectors that tell robots from obstacles
 */
#ifndef KOBOT_RNB_MAP_H
#define KOBOT_RNB_MAP_H

#include <stddef.h>
#include <stdint.h>

#include "kobot_crc.h"
#include "kobot_map_types.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the register structs assume a little-endian CPU (the wire is little-endian)"
#endif

#define RNB_I2C_ADDRESS 0x60u
#define RNB_MAGIC 0x4252424Bu
#define RNB_PROTO_MAJOR 2u
#define RNB_PROTO_MINOR 2u
#define RNB_LAYOUT_HASH 0x8F5052BEu
#define RNB_MAP_SIZE 254u
#define RNB_MAX_BLOCK_BYTES 64u

/* enum sector_class */
typedef enum {
    RNB_SECTOR_CLASS_NONE = 0, /* nothing within max_range */
    RNB_SECTOR_CLASS_OBSTACLE = 1, /* an object without a valid robot ID burst (wall, box) */
    RNB_SECTOR_CLASS_ROBOT = 2, /* an object that sent a valid robot ID burst */
    RNB_SECTOR_CLASS_NO_DATA = 3, /* the sector's sensor does not answer */
} rnb_sector_class_t;

/* enum reset_cause */
typedef enum {
    RNB_RESET_CAUSE_UNKNOWN = 0, /* no reset flag was set */
    RNB_RESET_CAUSE_POWER_ON = 1, /* power-on / power-down reset */
    RNB_RESET_CAUSE_PIN = 2, /* NRST pin */
    RNB_RESET_CAUSE_WATCHDOG = 3, /* independent or window watchdog */
    RNB_RESET_CAUSE_SOFTWARE = 4, /* software reset (SYSRESETREQ) */
    RNB_RESET_CAUSE_BROWN_OUT = 5, /* supply dropped below the PVD threshold before the reset */
} rnb_reset_cause_t;

/* bit-field status */
#define RNB_STATUS_CMD_TIMEOUT (1u << 0) /* no valid command for command_timeout_ms (the board keeps ranging) */
#define RNB_STATUS_CLAMPED (1u << 1) /* a written value was outside its range and was clamped */
#define RNB_STATUS_CRC_ERROR (1u << 2) /* a write was rejected because its block check (CRC-16) did not match */
#define RNB_STATUS_WRITE_REJECTED (1u << 3) /* a write to a read-only register, a hole, past the map, a partial block or an unknown enum value was rejected */
#define RNB_STATUS_BUS_ERROR (1u << 4) /* the I2C slave peripheral saw a bus error, arbitration loss or overrun */
#define RNB_STATUS_WATCHDOG_RESET (1u << 5) /* the last reset was caused by the watchdog */
#define RNB_STATUS_BROWN_OUT (1u << 6) /* the last reset followed a supply brown-out */
#define RNB_STATUS_SENSOR_FAULT (1u << 7) /* at least one ranging sensor does not answer (see sensor_ok) */
#define RNB_STATUS_EMITTER_OFF (1u << 8) /* IR emission is disabled: other robots see this one as an obstacle */
#define RNB_STATUS_IR_SENT (1u << 9) /* a data frame from the IR outbox went on air whole */
#define RNB_STATUS_IR_RECEIVED (1u << 10) /* the IR inbox holds a frame not yet consumed (ir_rx_tag != 0) */
#define RNB_STATUS_IR_CRC_FAILED (1u << 11) /* an IR data frame was heard whole but its CRC-16 did not match (err_ir_crc) */
#define RNB_STATUS_IR_COLLIDED (1u << 12) /* an IR data frame was broken: one heard broken after its header (another transmission, or noise), or this board's own frame aborted because another carrier appeared in its spaces (err_ir_collision) */
#define RNB_STATUS_IR_TX_BUSY (1u << 13) /* the IR outbox holds a frame waiting for the channel or on air */
#define RNB_STATUS_STICKY_MASK 0x1A7Eu

/* register offsets, counts, limits (raw) and scales (SI per raw count) */
#define RNB_REG_LEGACY_LEVEL 0x00u /* u8[8] ro [count] */
#define RNB_REG_LEGACY_LEVEL_COUNT 8u
#define RNB_REG_MAGIC 0x08u /* u32 ro */
#define RNB_REG_LAYOUT_HASH 0x0Cu /* u32 ro */
#define RNB_REG_PROTO_MAJOR 0x10u /* u8 ro */
#define RNB_REG_PROTO_MINOR 0x11u /* u8 ro */
#define RNB_REG_FW_MAJOR 0x12u /* u8 ro */
#define RNB_REG_FW_MINOR 0x13u /* u8 ro */
#define RNB_REG_FW_PATCH 0x14u /* u8 ro */
#define RNB_REG_HW_REV 0x15u /* u8 ro */
#define RNB_REG_IDENTITY_CRC 0x16u /* crc16 ro */
#define RNB_REG_STATUS_CLEAR 0x18u /* u16 rw */
#define RNB_REG_EMITTER_ENABLE 0x1Au /* u8 rw */
#define RNB_REG_EMITTER_ENABLE_MIN (0)
#define RNB_REG_EMITTER_ENABLE_MAX (1)
#define RNB_REG_IR_RX_CONSUME 0x1Bu /* u8 rw [count] */
#define RNB_REG_COMMAND_CRC 0x1Cu /* crc16 rw */
#define RNB_REG_COMMAND_TIMEOUT_MS 0x20u /* u16 rw [s] */
#define RNB_REG_COMMAND_TIMEOUT_MS_SCALE 0.001f /* 0.001 s per count */
#define RNB_REG_COMMAND_TIMEOUT_MS_MIN (50)
#define RNB_REG_COMMAND_TIMEOUT_MS_MAX (10000)
#define RNB_REG_MAX_RANGE 0x22u /* u16 rw [m] */
#define RNB_REG_MAX_RANGE_SCALE 0.001f /* 0.001 m per count */
#define RNB_REG_MAX_RANGE_MIN (20)
#define RNB_REG_MAX_RANGE_MAX (2000)
#define RNB_REG_ROBOT_ID 0x24u /* u8 rw [count] */
#define RNB_REG_ROBOT_ID_MIN (0)
#define RNB_REG_ROBOT_ID_MAX (254)
#define RNB_REG_SAMPLE_RATE 0x25u /* u8 rw [Hz] */
#define RNB_REG_SAMPLE_RATE_MIN (5)
#define RNB_REG_SAMPLE_RATE_MAX (50)
#define RNB_REG_MEDIAN_WINDOW 0x26u /* u8 rw [count] */
#define RNB_REG_MEDIAN_WINDOW_MIN (1)
#define RNB_REG_MEDIAN_WINDOW_MAX (7)
#define RNB_REG_CONFIG_RESERVED 0x27u /* u8 rw */
#define RNB_REG_CONFIG_RESERVED_MIN (0)
#define RNB_REG_CONFIG_RESERVED_MAX (0)
#define RNB_REG_MAX_RANGE_STEP 0x28u /* u16 rw [m] */
#define RNB_REG_MAX_RANGE_STEP_SCALE 0.001f /* 0.001 m per count */
#define RNB_REG_MAX_RANGE_STEP_MIN (1)
#define RNB_REG_MAX_RANGE_STEP_MAX (2000)
#define RNB_REG_CONFIG_CRC 0x2Au /* crc16 rw */
#define RNB_REG_SEQ 0x30u /* u32 ro */
#define RNB_REG_UPTIME 0x34u /* u32 ro [s] */
#define RNB_REG_UPTIME_SCALE 0.001f /* 0.001 s per count */
#define RNB_REG_STATUS 0x38u /* u16 ro */
#define RNB_REG_SENSOR_OK 0x3Au /* u8 ro */
#define RNB_REG_TELEMETRY_RESERVED 0x3Bu /* u8 ro */
#define RNB_REG_RANGE 0x3Cu /* u16[8] ro [m] */
#define RNB_REG_RANGE_COUNT 8u
#define RNB_REG_RANGE_SCALE 0.001f /* 0.001 m per count */
#define RNB_REG_SECTOR_CLASS 0x4Cu /* u8[8] ro */
#define RNB_REG_SECTOR_CLASS_COUNT 8u
#define RNB_REG_SECTOR_CLASS_MIN (0)
#define RNB_REG_SECTOR_CLASS_MAX (3)
#define RNB_REG_SIGNAL 0x54u /* u8[8] ro [count] */
#define RNB_REG_SIGNAL_COUNT 8u
#define RNB_REG_ROBOT_ID_SEEN 0x5Cu /* u8[8] ro [count] */
#define RNB_REG_ROBOT_ID_SEEN_COUNT 8u
#define RNB_REG_NEAREST_ROBOT_RANGE 0x64u /* u16 ro [m] */
#define RNB_REG_NEAREST_ROBOT_RANGE_SCALE 0.001f /* 0.001 m per count */
#define RNB_REG_NEAREST_ROBOT_BEARING 0x66u /* i16 ro [rad] */
#define RNB_REG_NEAREST_ROBOT_BEARING_SCALE 0.001f /* 0.001 rad per count */
#define RNB_REG_NEAREST_OBSTACLE_RANGE 0x68u /* u16 ro [m] */
#define RNB_REG_NEAREST_OBSTACLE_RANGE_SCALE 0.001f /* 0.001 m per count */
#define RNB_REG_NEAREST_OBSTACLE_BEARING 0x6Au /* i16 ro [rad] */
#define RNB_REG_NEAREST_OBSTACLE_BEARING_SCALE 0.001f /* 0.001 rad per count */
#define RNB_REG_NEAREST_ROBOT_ID 0x6Cu /* u8 ro [count] */
#define RNB_REG_TELEMETRY_RESERVED2 0x6Du /* u8 ro */
#define RNB_REG_TELEMETRY_CRC 0x6Eu /* crc16 ro */
#define RNB_REG_ERR_CRC 0x70u /* u16 ro */
#define RNB_REG_ERR_REJECTED 0x72u /* u16 ro */
#define RNB_REG_ERR_CLAMPED 0x74u /* u16 ro */
#define RNB_REG_ERR_TIMEOUT 0x76u /* u16 ro */
#define RNB_REG_ERR_BUS 0x78u /* u16 ro */
#define RNB_REG_ERR_I2C_RESET 0x7Au /* u16 ro */
#define RNB_REG_ERR_SENSOR 0x7Cu /* u16 ro */
#define RNB_REG_RESET_CAUSE 0x7Eu /* u8 ro */
#define RNB_REG_RESET_CAUSE_MIN (0)
#define RNB_REG_RESET_CAUSE_MAX (5)
#define RNB_REG_DIAGNOSTICS_RESERVED 0x7Fu /* u8 ro */
#define RNB_REG_ERR_IR_CRC 0x80u /* u16 ro */
#define RNB_REG_ERR_IR_COLLISION 0x82u /* u16 ro */
#define RNB_REG_ERR_IR_DROPPED 0x84u /* u16 ro */
#define RNB_REG_DIAGNOSTICS_CRC 0x86u /* crc16 ro */
#define RNB_REG_IR_TX_SEND 0x88u /* u8 wo */
#define RNB_REG_IR_TX_SEND_MIN (0)
#define RNB_REG_IR_TX_SEND_MAX (1)
#define RNB_REG_IR_TX_TYPE 0x89u /* u8 wo [count] */
#define RNB_REG_IR_TX_SEQ 0x8Au /* u8 wo [count] */
#define RNB_REG_IR_TX_LEN 0x8Bu /* u8 wo [count] */
#define RNB_REG_IR_TX_LEN_MIN (0)
#define RNB_REG_IR_TX_LEN_MAX (48)
#define RNB_REG_IR_TX_PAYLOAD 0x8Cu /* u8[48] wo */
#define RNB_REG_IR_TX_PAYLOAD_COUNT 48u
#define RNB_REG_IR_TX_MAC 0xBCu /* u8[4] wo */
#define RNB_REG_IR_TX_MAC_COUNT 4u
#define RNB_REG_IR_OUTBOX_CRC 0xC0u /* crc16 wo */
#define RNB_REG_IR_RX_TAG 0xC2u /* u8 ro [count] */
#define RNB_REG_IR_RX_SENDER 0xC3u /* u8 ro [count] */
#define RNB_REG_IR_RX_TYPE 0xC4u /* u8 ro [count] */
#define RNB_REG_IR_RX_SEQ 0xC5u /* u8 ro [count] */
#define RNB_REG_IR_RX_LEN 0xC6u /* u8 ro [count] */
#define RNB_REG_IR_RX_SECTOR 0xC7u /* u8 ro [count] */
#define RNB_REG_IR_RX_PAYLOAD 0xC8u /* u8[48] ro */
#define RNB_REG_IR_RX_PAYLOAD_COUNT 48u
#define RNB_REG_IR_RX_MAC 0xF8u /* u8[4] ro */
#define RNB_REG_IR_RX_MAC_COUNT 4u
#define RNB_REG_IR_INBOX_CRC 0xFCu /* crc16 ro */

/* block legacy (legacy): 0x00..0x07, 8 bytes */
#define RNB_BLOCK_LEGACY_OFFSET 0x00u
#define RNB_BLOCK_LEGACY_SIZE 8u
typedef struct __attribute__((packed)) {
    uint8_t legacy_level[8];
} rnb_legacy_t;
_Static_assert(sizeof(rnb_legacy_t) == 8u, "legacy: size");
_Static_assert(offsetof(rnb_legacy_t, legacy_level) == 0x00u, "legacy.legacy_level: offset");

/* block identity (identity): 0x08..0x17, 16 bytes */
#define RNB_BLOCK_IDENTITY_OFFSET 0x08u
#define RNB_BLOCK_IDENTITY_SIZE 16u
typedef struct __attribute__((packed)) {
    uint32_t magic;
    uint32_t layout_hash;
    uint8_t proto_major;
    uint8_t proto_minor;
    uint8_t fw_major;
    uint8_t fw_minor;
    uint8_t fw_patch;
    uint8_t hw_rev;
    uint8_t identity_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_identity_t;
_Static_assert(sizeof(rnb_identity_t) == 16u, "identity: size");
_Static_assert(offsetof(rnb_identity_t, magic) == 0x00u, "identity.magic: offset");
_Static_assert(offsetof(rnb_identity_t, layout_hash) == 0x04u, "identity.layout_hash: offset");
_Static_assert(offsetof(rnb_identity_t, proto_major) == 0x08u, "identity.proto_major: offset");
_Static_assert(offsetof(rnb_identity_t, proto_minor) == 0x09u, "identity.proto_minor: offset");
_Static_assert(offsetof(rnb_identity_t, fw_major) == 0x0Au, "identity.fw_major: offset");
_Static_assert(offsetof(rnb_identity_t, fw_minor) == 0x0Bu, "identity.fw_minor: offset");
_Static_assert(offsetof(rnb_identity_t, fw_patch) == 0x0Cu, "identity.fw_patch: offset");
_Static_assert(offsetof(rnb_identity_t, hw_rev) == 0x0Du, "identity.hw_rev: offset");
_Static_assert(offsetof(rnb_identity_t, identity_crc) == 0x0Eu, "identity.identity_crc: offset");

/* block command (command): 0x18..0x1D, 6 bytes */
#define RNB_BLOCK_COMMAND_OFFSET 0x18u
#define RNB_BLOCK_COMMAND_SIZE 6u
typedef struct __attribute__((packed)) {
    uint16_t status_clear;
    uint8_t emitter_enable;
    uint8_t ir_rx_consume;
    uint8_t command_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_command_t;
_Static_assert(sizeof(rnb_command_t) == 6u, "command: size");
_Static_assert(offsetof(rnb_command_t, status_clear) == 0x00u, "command.status_clear: offset");
_Static_assert(offsetof(rnb_command_t, emitter_enable) == 0x02u, "command.emitter_enable: offset");
_Static_assert(offsetof(rnb_command_t, ir_rx_consume) == 0x03u, "command.ir_rx_consume: offset");
_Static_assert(offsetof(rnb_command_t, command_crc) == 0x04u, "command.command_crc: offset");

/* block config (config): 0x20..0x2B, 12 bytes */
#define RNB_BLOCK_CONFIG_OFFSET 0x20u
#define RNB_BLOCK_CONFIG_SIZE 12u
typedef struct __attribute__((packed)) {
    uint16_t command_timeout_ms;
    uint16_t max_range;
    uint8_t robot_id;
    uint8_t sample_rate;
    uint8_t median_window;
    uint8_t config_reserved;
    uint16_t max_range_step;
    uint8_t config_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_config_t;
_Static_assert(sizeof(rnb_config_t) == 12u, "config: size");
_Static_assert(offsetof(rnb_config_t, command_timeout_ms) == 0x00u, "config.command_timeout_ms: offset");
_Static_assert(offsetof(rnb_config_t, max_range) == 0x02u, "config.max_range: offset");
_Static_assert(offsetof(rnb_config_t, robot_id) == 0x04u, "config.robot_id: offset");
_Static_assert(offsetof(rnb_config_t, sample_rate) == 0x05u, "config.sample_rate: offset");
_Static_assert(offsetof(rnb_config_t, median_window) == 0x06u, "config.median_window: offset");
_Static_assert(offsetof(rnb_config_t, config_reserved) == 0x07u, "config.config_reserved: offset");
_Static_assert(offsetof(rnb_config_t, max_range_step) == 0x08u, "config.max_range_step: offset");
_Static_assert(offsetof(rnb_config_t, config_crc) == 0x0Au, "config.config_crc: offset");

/* block telemetry (telemetry): 0x30..0x6F, 64 bytes */
#define RNB_BLOCK_TELEMETRY_OFFSET 0x30u
#define RNB_BLOCK_TELEMETRY_SIZE 64u
typedef struct __attribute__((packed)) {
    uint32_t seq;
    uint32_t uptime;
    uint16_t status;
    uint8_t sensor_ok;
    uint8_t telemetry_reserved;
    uint16_t range[8];
    uint8_t sector_class[8];
    uint8_t signal[8];
    uint8_t robot_id_seen[8];
    uint16_t nearest_robot_range;
    int16_t nearest_robot_bearing;
    uint16_t nearest_obstacle_range;
    int16_t nearest_obstacle_bearing;
    uint8_t nearest_robot_id;
    uint8_t telemetry_reserved2;
    uint8_t telemetry_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_telemetry_t;
_Static_assert(sizeof(rnb_telemetry_t) == 64u, "telemetry: size");
_Static_assert(offsetof(rnb_telemetry_t, seq) == 0x00u, "telemetry.seq: offset");
_Static_assert(offsetof(rnb_telemetry_t, uptime) == 0x04u, "telemetry.uptime: offset");
_Static_assert(offsetof(rnb_telemetry_t, status) == 0x08u, "telemetry.status: offset");
_Static_assert(offsetof(rnb_telemetry_t, sensor_ok) == 0x0Au, "telemetry.sensor_ok: offset");
_Static_assert(offsetof(rnb_telemetry_t, telemetry_reserved) == 0x0Bu, "telemetry.telemetry_reserved: offset");
_Static_assert(offsetof(rnb_telemetry_t, range) == 0x0Cu, "telemetry.range: offset");
_Static_assert(offsetof(rnb_telemetry_t, sector_class) == 0x1Cu, "telemetry.sector_class: offset");
_Static_assert(offsetof(rnb_telemetry_t, signal) == 0x24u, "telemetry.signal: offset");
_Static_assert(offsetof(rnb_telemetry_t, robot_id_seen) == 0x2Cu, "telemetry.robot_id_seen: offset");
_Static_assert(offsetof(rnb_telemetry_t, nearest_robot_range) == 0x34u, "telemetry.nearest_robot_range: offset");
_Static_assert(offsetof(rnb_telemetry_t, nearest_robot_bearing) == 0x36u, "telemetry.nearest_robot_bearing: offset");
_Static_assert(offsetof(rnb_telemetry_t, nearest_obstacle_range) == 0x38u, "telemetry.nearest_obstacle_range: offset");
_Static_assert(offsetof(rnb_telemetry_t, nearest_obstacle_bearing) == 0x3Au, "telemetry.nearest_obstacle_bearing: offset");
_Static_assert(offsetof(rnb_telemetry_t, nearest_robot_id) == 0x3Cu, "telemetry.nearest_robot_id: offset");
_Static_assert(offsetof(rnb_telemetry_t, telemetry_reserved2) == 0x3Du, "telemetry.telemetry_reserved2: offset");
_Static_assert(offsetof(rnb_telemetry_t, telemetry_crc) == 0x3Eu, "telemetry.telemetry_crc: offset");

/* block diagnostics (diagnostics): 0x70..0x87, 24 bytes */
#define RNB_BLOCK_DIAGNOSTICS_OFFSET 0x70u
#define RNB_BLOCK_DIAGNOSTICS_SIZE 24u
typedef struct __attribute__((packed)) {
    uint16_t err_crc;
    uint16_t err_rejected;
    uint16_t err_clamped;
    uint16_t err_timeout;
    uint16_t err_bus;
    uint16_t err_i2c_reset;
    uint16_t err_sensor;
    uint8_t reset_cause;
    uint8_t diagnostics_reserved;
    uint16_t err_ir_crc;
    uint16_t err_ir_collision;
    uint16_t err_ir_dropped;
    uint8_t diagnostics_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_diagnostics_t;
_Static_assert(sizeof(rnb_diagnostics_t) == 24u, "diagnostics: size");
_Static_assert(offsetof(rnb_diagnostics_t, err_crc) == 0x00u, "diagnostics.err_crc: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_rejected) == 0x02u, "diagnostics.err_rejected: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_clamped) == 0x04u, "diagnostics.err_clamped: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_timeout) == 0x06u, "diagnostics.err_timeout: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_bus) == 0x08u, "diagnostics.err_bus: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_i2c_reset) == 0x0Au, "diagnostics.err_i2c_reset: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_sensor) == 0x0Cu, "diagnostics.err_sensor: offset");
_Static_assert(offsetof(rnb_diagnostics_t, reset_cause) == 0x0Eu, "diagnostics.reset_cause: offset");
_Static_assert(offsetof(rnb_diagnostics_t, diagnostics_reserved) == 0x0Fu, "diagnostics.diagnostics_reserved: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_ir_crc) == 0x10u, "diagnostics.err_ir_crc: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_ir_collision) == 0x12u, "diagnostics.err_ir_collision: offset");
_Static_assert(offsetof(rnb_diagnostics_t, err_ir_dropped) == 0x14u, "diagnostics.err_ir_dropped: offset");
_Static_assert(offsetof(rnb_diagnostics_t, diagnostics_crc) == 0x16u, "diagnostics.diagnostics_crc: offset");

/* block ir_outbox (bridge): 0x88..0xC1, 58 bytes */
#define RNB_BLOCK_IR_OUTBOX_OFFSET 0x88u
#define RNB_BLOCK_IR_OUTBOX_SIZE 58u
typedef struct __attribute__((packed)) {
    uint8_t ir_tx_send;
    uint8_t ir_tx_type;
    uint8_t ir_tx_seq;
    uint8_t ir_tx_len;
    uint8_t ir_tx_payload[48];
    uint8_t ir_tx_mac[4];
    uint8_t ir_outbox_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_ir_outbox_t;
_Static_assert(sizeof(rnb_ir_outbox_t) == 58u, "ir_outbox: size");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_send) == 0x00u, "ir_outbox.ir_tx_send: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_type) == 0x01u, "ir_outbox.ir_tx_type: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_seq) == 0x02u, "ir_outbox.ir_tx_seq: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_len) == 0x03u, "ir_outbox.ir_tx_len: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_payload) == 0x04u, "ir_outbox.ir_tx_payload: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_tx_mac) == 0x34u, "ir_outbox.ir_tx_mac: offset");
_Static_assert(offsetof(rnb_ir_outbox_t, ir_outbox_crc) == 0x38u, "ir_outbox.ir_outbox_crc: offset");

/* block ir_inbox (bridge): 0xC2..0xFD, 60 bytes */
#define RNB_BLOCK_IR_INBOX_OFFSET 0xC2u
#define RNB_BLOCK_IR_INBOX_SIZE 60u
typedef struct __attribute__((packed)) {
    uint8_t ir_rx_tag;
    uint8_t ir_rx_sender;
    uint8_t ir_rx_type;
    uint8_t ir_rx_seq;
    uint8_t ir_rx_len;
    uint8_t ir_rx_sector;
    uint8_t ir_rx_payload[48];
    uint8_t ir_rx_mac[4];
    uint8_t ir_inbox_crc[2]; /* block check, big-endian (kobot_block_crc) */
} rnb_ir_inbox_t;
_Static_assert(sizeof(rnb_ir_inbox_t) == 60u, "ir_inbox: size");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_tag) == 0x00u, "ir_inbox.ir_rx_tag: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_sender) == 0x01u, "ir_inbox.ir_rx_sender: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_type) == 0x02u, "ir_inbox.ir_rx_type: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_seq) == 0x03u, "ir_inbox.ir_rx_seq: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_len) == 0x04u, "ir_inbox.ir_rx_len: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_sector) == 0x05u, "ir_inbox.ir_rx_sector: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_payload) == 0x06u, "ir_inbox.ir_rx_payload: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_rx_mac) == 0x36u, "ir_inbox.ir_rx_mac: offset");
_Static_assert(offsetof(rnb_ir_inbox_t, ir_inbox_crc) == 0x3Au, "ir_inbox.ir_inbox_crc: offset");

/* the map descriptor the spec-driven register file serves (in rnb_map.c) */
extern const kobot_map_t RNB_MAP;
extern const uint8_t RNB_RESET_IMAGE[RNB_MAP_SIZE];

#endif /* KOBOT_RNB_MAP_H */
