/*
 * Generated from protocol/rnb.toml by `kobot protocol generate`.
 * DO NOT EDIT: change the spec and regenerate (`make generate`).
 */
#include "rnb_map.h"

const uint8_t RNB_RESET_IMAGE[RNB_MAP_SIZE] = {
    0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x4B, 0x42, 0x52, 0x42,
    0xBE, 0x52, 0x50, 0x8F, 0x02, 0x02, 0x00, 0x00, 0x00, 0x00, 0x7A, 0xF7,
    0x00, 0x00, 0x01, 0x00, 0xE9, 0x88, 0x00, 0x00, 0xE8, 0x03, 0xC8, 0x00,
    0x00, 0x19, 0x03, 0x00, 0x3C, 0x00, 0x64, 0xED, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xFF, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF,
    0xFF, 0xFF, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0xFF, 0x00, 0xA6, 0xF0, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x39, 0x08, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0xF5, 0x6F, 0x00, 0xFF, 0x00, 0x00, 0x00, 0xFF, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x7C, 0x8E,
};

static const kobot_reg_desc_t rnb_regs[] = {
    {0x00, KOBOT_TYPE_U8, 8, KOBOT_ACCESS_RO, 0, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* legacy_level */
    {0x08, KOBOT_TYPE_U32, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* magic */
    {0x0C, KOBOT_TYPE_U32, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* layout_hash */
    {0x10, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* proto_major */
    {0x11, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* proto_minor */
    {0x12, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* fw_major */
    {0x13, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* fw_minor */
    {0x14, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* fw_patch */
    {0x15, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* hw_rev */
    {0x16, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RO, 1, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* identity_crc */
    {0x18, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RW, 2, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* status_clear */
    {0x1A, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 2, 1, {.i = 0}, {.i = 1}, 0x00000000u}, /* emitter_enable */
    {0x1B, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 2, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_consume */
    {0x1C, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RW, 2, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* command_crc */
    {0x20, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 50}, {.i = 10000}, 0x00000000u}, /* command_timeout_ms */
    {0x22, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 20}, {.i = 2000}, 0x00000000u}, /* max_range */
    {0x24, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 0}, {.i = 254}, 0x00000000u}, /* robot_id */
    {0x25, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 5}, {.i = 50}, 0x00000000u}, /* sample_rate */
    {0x26, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 1}, {.i = 7}, 0x00000000u}, /* median_window */
    {0x27, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 0}, {.i = 0}, 0x00000000u}, /* config_reserved */
    {0x28, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RW, 3, 1, {.i = 1}, {.i = 2000}, 0x00000000u}, /* max_range_step */
    {0x2A, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RW, 3, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* config_crc */
    {0x30, KOBOT_TYPE_U32, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* seq */
    {0x34, KOBOT_TYPE_U32, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* uptime */
    {0x38, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* status */
    {0x3A, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* sensor_ok */
    {0x3B, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* telemetry_reserved */
    {0x3C, KOBOT_TYPE_U16, 8, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* range */
    {0x4C, KOBOT_TYPE_U8, 8, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 3}, 0x0000000Fu}, /* sector_class */
    {0x54, KOBOT_TYPE_U8, 8, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* signal */
    {0x5C, KOBOT_TYPE_U8, 8, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* robot_id_seen */
    {0x64, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* nearest_robot_range */
    {0x66, KOBOT_TYPE_I16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* nearest_robot_bearing */
    {0x68, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* nearest_obstacle_range */
    {0x6A, KOBOT_TYPE_I16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* nearest_obstacle_bearing */
    {0x6C, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* nearest_robot_id */
    {0x6D, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* telemetry_reserved2 */
    {0x6E, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RO, 4, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* telemetry_crc */
    {0x70, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_crc */
    {0x72, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_rejected */
    {0x74, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_clamped */
    {0x76, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_timeout */
    {0x78, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_bus */
    {0x7A, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_i2c_reset */
    {0x7C, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_sensor */
    {0x7E, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 5}, 0x0000003Fu}, /* reset_cause */
    {0x7F, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* diagnostics_reserved */
    {0x80, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_ir_crc */
    {0x82, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_ir_collision */
    {0x84, KOBOT_TYPE_U16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* err_ir_dropped */
    {0x86, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RO, 5, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* diagnostics_crc */
    {0x88, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_WO, 6, 1, {.i = 0}, {.i = 1}, 0x00000000u}, /* ir_tx_send */
    {0x89, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_WO, 6, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_tx_type */
    {0x8A, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_WO, 6, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_tx_seq */
    {0x8B, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_WO, 6, 1, {.i = 0}, {.i = 48}, 0x00000000u}, /* ir_tx_len */
    {0x8C, KOBOT_TYPE_U8, 48, KOBOT_ACCESS_WO, 6, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_tx_payload */
    {0xBC, KOBOT_TYPE_U8, 4, KOBOT_ACCESS_WO, 6, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_tx_mac */
    {0xC0, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_WO, 6, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_outbox_crc */
    {0xC2, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_tag */
    {0xC3, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_sender */
    {0xC4, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_type */
    {0xC5, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_seq */
    {0xC6, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_len */
    {0xC7, KOBOT_TYPE_U8, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_sector */
    {0xC8, KOBOT_TYPE_U8, 48, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_payload */
    {0xF8, KOBOT_TYPE_U8, 4, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_rx_mac */
    {0xFC, KOBOT_TYPE_CRC16, 1, KOBOT_ACCESS_RO, 7, 0, {.i = 0}, {.i = 0}, 0x00000000u}, /* ir_inbox_crc */
};

static const kobot_block_desc_t rnb_blocks[] = {
    {0x00, 8, KOBOT_BLOCK_LEGACY, 0, 0, 0}, /* legacy */
    {0x08, 16, KOBOT_BLOCK_IDENTITY, 1, 0, 0}, /* identity */
    {0x18, 6, KOBOT_BLOCK_COMMAND, 1, 1, 1}, /* command */
    {0x20, 12, KOBOT_BLOCK_CONFIG, 1, 1, 0}, /* config */
    {0x30, 64, KOBOT_BLOCK_TELEMETRY, 1, 0, 0}, /* telemetry */
    {0x70, 24, KOBOT_BLOCK_DIAGNOSTICS, 1, 0, 0}, /* diagnostics */
    {0x88, 58, KOBOT_BLOCK_BRIDGE, 1, 1, 0}, /* ir_outbox */
    {0xC2, 60, KOBOT_BLOCK_BRIDGE, 1, 0, 0}, /* ir_inbox */
};

const kobot_map_t RNB_MAP = {
    .board = "rnb",
    .i2c_address = RNB_I2C_ADDRESS,
    .map_size = RNB_MAP_SIZE,
    .regs = rnb_regs,
    .n_regs = sizeof(rnb_regs) / sizeof(rnb_regs[0]),
    .blocks = rnb_blocks,
    .n_blocks = sizeof(rnb_blocks) / sizeof(rnb_blocks[0]),
    .reset_image = RNB_RESET_IMAGE,
    .off_status = RNB_REG_STATUS,
    .off_status_clear = RNB_REG_STATUS_CLEAR,
    .off_command_timeout_ms = RNB_REG_COMMAND_TIMEOUT_MS,
    .off_err_crc = RNB_REG_ERR_CRC,
    .off_err_rejected = RNB_REG_ERR_REJECTED,
    .off_err_clamped = RNB_REG_ERR_CLAMPED,
    .off_err_timeout = RNB_REG_ERR_TIMEOUT,
    .off_seq = RNB_REG_SEQ,
    .telemetry_block = 4,
    .command_block = 2,
    .flag_cmd_timeout = 0x0001u,
    .flag_clamped = 0x0002u,
    .flag_crc_error = 0x0004u,
    .flag_write_rejected = 0x0008u,
};
