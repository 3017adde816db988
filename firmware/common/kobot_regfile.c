/* Spec-driven register file: see kobot_regfile.h for the model and protocol/README.md for the
 * semantics. Every branch mirrors kobot.protocol.regfile, the executable reference. */
#include "kobot_regfile.h"

#include <stdatomic.h>
#include <string.h>

#include "kobot_crc.h"

#define NO_READ KOBOT_REGFILE_NO_READ
#define READ_PAST_MAP 0xFFu /* an idle bus reads high */

static void publish(kobot_regfile_t *rf);

static const uint8_t type_size[] = {
    [KOBOT_TYPE_U8] = 1, [KOBOT_TYPE_I8] = 1, [KOBOT_TYPE_U16] = 2, [KOBOT_TYPE_I16] = 2,
    [KOBOT_TYPE_U32] = 4, [KOBOT_TYPE_I32] = 4, [KOBOT_TYPE_F32] = 4, [KOBOT_TYPE_CRC16] = 2,
};

static size_t reg_bytes(const kobot_reg_desc_t *reg)
{
    return (size_t)reg->count * type_size[reg->type];
}

static void fix_crc(const kobot_map_t *map, uint8_t *image, const kobot_block_desc_t *blk)
{
    if (blk->has_crc) {
        kobot_block_seal(map->i2c_address, blk->offset, image + blk->offset, blk->size);
    }
}

/* All zeros is what a stuck bus or an erased buffer sends: never a configuration. */
static bool all_zero(const uint8_t *p, size_t n)
{
    while (n--) {
        if (*p++) {
            return false;
        }
    }
    return true;
}

/* A published copy that may be changed now, to be handed to commit_change() when done. With
 * immediate apply (the caller masks the I2C interrupts) that is the current copy unless a read
 * streams from it. With deferred apply nothing is masked and the interrupt may latch the
 * current copy at any moment, so the change always goes into a fresh copy that is neither the
 * current one nor the one being read; commit_change() then makes it current with one store. */
static uint8_t change_begin(kobot_regfile_t *rf)
{
    uint8_t cur = rf->current;
    uint8_t reading = rf->reading;
    if (!rf->defer_apply && reading != cur) {
        return cur;
    }
    uint8_t next = (uint8_t)((cur + 1u) % 3u);
    if (next == reading) {
        next = (uint8_t)((next + 1u) % 3u);
    }
    memcpy(rf->published[next], rf->published[cur], rf->map->map_size);
    return next;
}

static void commit_change(kobot_regfile_t *rf, uint8_t index)
{
    atomic_signal_fence(memory_order_release); /* the copy is complete before it is current */
    rf->current = index;
}

void kobot_regfile_init(kobot_regfile_t *rf, const kobot_map_t *map, uint8_t *storage,
                        uint16_t sticky_mask)
{
    size_t n = map->map_size;
    memset(rf, 0, sizeof *rf);
    rf->map = map;
    rf->sticky_mask = sticky_mask;
    rf->working = storage;
    for (unsigned i = 0; i < 3; i++) {
        rf->published[i] = storage + (i + 1u) * n;
        memcpy(rf->published[i], map->reset_image, n);
    }
    rf->pending = storage + 4u * n;
    rf->handoff = storage + 5u * n;
    memcpy(rf->working, map->reset_image, n);
    unsigned r = 0;
    for (unsigned b = 0; b < map->n_blocks && b < KOBOT_REGFILE_MAX_BLOCKS; b++) {
        while (r < map->n_regs && map->regs[r].offset < map->blocks[b].offset) {
            r++;
        }
        rf->first_reg[b] = (uint8_t)r;
    }
    rf->current = 0;
    rf->reading = NO_READ;
}

/* ------------------------------------------------------------------ bus side */

static void finish_read(kobot_regfile_t *rf)
{
    if (rf->reading != NO_READ) {
        rf->pointer = rf->read_pos;
        rf->reading = NO_READ;
    }
}

void kobot_regfile_start_write(kobot_regfile_t *rf)
{
    finish_read(rf);
    rf->in_write = 1;
    rf->have_pointer = 0;
    rf->write_len = 0;
}

void kobot_regfile_rx(kobot_regfile_t *rf, uint8_t byte)
{
    if (!rf->in_write) {
        return; /* a byte without an address phase: ignore, as the peripheral would */
    }
    if (!rf->have_pointer) {
        rf->pointer = byte;
        rf->write_start = byte;
        rf->have_pointer = 1;
        return;
    }
    uint32_t at = (uint32_t)rf->write_start + rf->write_len;
    if (at < rf->map->map_size) {
        rf->pending[at] = byte;
    }
    /* Bytes past the map are only counted: the write is then refused as a whole at STOP. */
    if (rf->write_len < 0xFFFFFFu) {
        rf->write_len++;
    }
}

void kobot_regfile_start_read(kobot_regfile_t *rf)
{
    /* A repeated start after data bytes leaves the write pending until STOP. */
    rf->reading = rf->current;
    rf->read_pos = rf->pointer;
}

uint8_t kobot_regfile_tx(kobot_regfile_t *rf)
{
    if (rf->reading == NO_READ) {
        kobot_regfile_start_read(rf); /* read without an address phase: latch now */
    }
    uint8_t pos = rf->read_pos;
    rf->read_pos = (uint8_t)(pos + 1u);
    return pos < rf->map->map_size ? rf->published[rf->reading][pos] : READ_PAST_MAP;
}

void kobot_regfile_unread(kobot_regfile_t *rf)
{
    if (rf->reading != NO_READ) {
        rf->read_pos = (uint8_t)(rf->read_pos - 1u);
    }
}

static void bump_counter(kobot_regfile_t *rf, uint8_t offset)
{
    uint16_t v = kobot_get_u16(rf->working + offset);
    if (v != 0xFFFFu) {
        kobot_put_u16(rf->working + offset, (uint16_t)(v + 1u));
    }
}

static void reject(kobot_regfile_t *rf, uint16_t flag)
{
    const kobot_map_t *map = rf->map;
    kobot_regfile_set_status(rf, flag, true);
    bump_counter(rf, flag == map->flag_crc_error ? map->off_err_crc : map->off_err_rejected);
}

static const kobot_block_desc_t *writable_block_at(const kobot_map_t *map, uint32_t offset)
{
    for (unsigned b = 0; b < map->n_blocks; b++) {
        if (map->blocks[b].offset == offset && map->blocks[b].writable) {
            return &map->blocks[b];
        }
    }
    return NULL;
}

static int64_t get_int(const uint8_t *p, uint8_t type)
{
    switch (type) {
    case KOBOT_TYPE_I8: return (int8_t)p[0];
    case KOBOT_TYPE_U16: return kobot_get_u16(p);
    case KOBOT_TYPE_I16: return (int16_t)kobot_get_u16(p);
    case KOBOT_TYPE_U32: return kobot_get_u32(p);
    case KOBOT_TYPE_I32: return (int32_t)kobot_get_u32(p);
    default: return p[0];
    }
}

static void put_int(uint8_t *p, uint8_t type, int64_t v)
{
    switch (type_size[type]) {
    case 1: p[0] = (uint8_t)v; break;
    case 2: kobot_put_u16(p, (uint16_t)v); break;
    default: kobot_put_u32(p, (uint32_t)v); break;
    }
}

typedef enum { VALUE_OK, VALUE_CLAMPED, VALUE_INVALID } value_check_t;

/* One element, in place: clamped into [min, max], or refused (unknown enum value, NaN). */
static value_check_t check_value(const kobot_reg_desc_t *reg, uint8_t *p)
{
    if (reg->type == KOBOT_TYPE_F32) {
        float f;
        memcpy(&f, p, sizeof f);
        float c = f;
        if (reg->has_limits) {
            if (c < reg->min.f) {
                c = reg->min.f;
            }
            if (c > reg->max.f) {
                c = reg->max.f;
            }
        }
        if (c != c) {
            return VALUE_INVALID; /* NaN cannot be ordered: refuse, never apply */
        }
        if (c == f) {
            return VALUE_OK;
        }
        memcpy(p, &c, sizeof c);
        return VALUE_CLAMPED;
    }
    int64_t v = get_int(p, reg->type);
    if (reg->enum_mask != 0u && !(v >= 0 && v < 32 && ((reg->enum_mask >> v) & 1u))) {
        return VALUE_INVALID;
    }
    if (reg->has_limits && v < reg->min.i) {
        put_int(p, reg->type, reg->min.i);
        return VALUE_CLAMPED;
    }
    if (reg->has_limits && v > reg->max.i) {
        put_int(p, reg->type, reg->max.i);
        return VALUE_CLAMPED;
    }
    return VALUE_OK;
}

/* The block a write of [start, start + len) of `bytes` lands on when it may be applied: inside
 * the map, one whole writable block, its CRC right, and not an all-zero config block. NULL when
 * it is rejected (the matching status flag and counter are set). */
static const kobot_block_desc_t *block_to_write(kobot_regfile_t *rf, const uint8_t *bytes,
                                                uint32_t start, uint32_t len)
{
    const kobot_map_t *map = rf->map;
    if (start + len > map->map_size) {
        reject(rf, map->flag_write_rejected); /* runs past the map */
        return NULL;
    }
    const kobot_block_desc_t *blk = writable_block_at(map, start);
    if (blk == NULL || blk->size != len) {
        reject(rf, map->flag_write_rejected); /* read-only, hole, partial block */
        return NULL;
    }
    const uint8_t *data = bytes + start;
    if (!kobot_block_check_ok(map->i2c_address, (uint8_t)start, data, len)) {
        reject(rf, map->flag_crc_error);
        return NULL;
    }
    if (blk->kind == KOBOT_BLOCK_CONFIG && all_zero(data, len - KOBOT_BLOCK_CRC_BYTES)) {
        reject(rf, map->flag_write_rejected);
        return NULL;
    }
    return blk;
}

/* The index of the first register of a block in the map's register table. */
static unsigned first_reg_of_block(const kobot_regfile_t *rf, unsigned block_index)
{
    const kobot_map_t *map = rf->map;
    if (block_index < KOBOT_REGFILE_MAX_BLOCKS) {
        return rf->first_reg[block_index];
    }
    unsigned first = 0;
    while (first < map->n_regs && map->regs[first].block != block_index) {
        first++; /* a map with very many blocks: no cached index, walk to it */
    }
    return first;
}

/* Every value of the block's registers checked against its range, clamped in `data` where the
 * spec says so: VALUE_INVALID at the first value that refuses the write, else VALUE_CLAMPED
 * when any value was clamped, else VALUE_OK. */
static value_check_t check_block_values(const kobot_map_t *map, unsigned first,
                                        unsigned block_index, uint8_t *data, uint32_t start)
{
    value_check_t result = VALUE_OK;
    for (unsigned r = first; r < map->n_regs && map->regs[r].block == block_index; r++) {
        const kobot_reg_desc_t *reg = &map->regs[r];
        if (reg->type == KOBOT_TYPE_CRC16) {
            continue;
        }
        for (unsigned e = 0; e < reg->count; e++) {
            value_check_t c = check_value(reg, data + (reg->offset - start) + e * type_size[reg->type]);
            if (c == VALUE_INVALID) {
                return VALUE_INVALID;
            }
            if (c == VALUE_CLAMPED) {
                result = VALUE_CLAMPED;
            }
        }
    }
    return result;
}

/* The checked block into the working image (its write-only registers read back as 0, its CRC
 * over what reads back) and from there into a published image as one change. Returns whether
 * the block holds the status-clear register, and its value in *status_clear. */
static bool publish_block(kobot_regfile_t *rf, const kobot_block_desc_t *blk, unsigned first,
                          const uint8_t *data, uint32_t start, uint32_t len,
                          uint16_t *status_clear)
{
    const kobot_map_t *map = rf->map;
    unsigned block_index = (unsigned)(blk - map->blocks);
    bool clears_status = false;
    memcpy(rf->working + start, data, len);
    for (unsigned r = first; r < map->n_regs && map->regs[r].block == block_index; r++) {
        const kobot_reg_desc_t *reg = &map->regs[r];
        if (reg->offset == map->off_status_clear) {
            clears_status = true;
            *status_clear = kobot_get_u16(data + (reg->offset - start));
        }
        if (reg->access == KOBOT_ACCESS_WO) {
            memset(rf->working + reg->offset, 0, reg_bytes(reg)); /* write-only reads as 0 */
        }
    }
    fix_crc(map, rf->working, blk); /* over what reads back, write-only bytes as 0 */
    uint8_t img = change_begin(rf);
    memcpy(rf->published[img] + start, rf->working + start, len);
    commit_change(rf, img);
    return clears_status;
}

static void apply_write(kobot_regfile_t *rf, uint8_t *bytes, uint32_t start, uint32_t len)
{
    const kobot_map_t *map = rf->map;
    const kobot_block_desc_t *blk = block_to_write(rf, bytes, start, len);
    if (blk == NULL) {
        return;
    }
    uint8_t *data = bytes + start;
    unsigned block_index = (unsigned)(blk - map->blocks);
    unsigned first = first_reg_of_block(rf, block_index);
    value_check_t values = check_block_values(map, first, block_index, data, start);
    if (values == VALUE_INVALID) {
        reject(rf, map->flag_write_rejected);
        return;
    }
    /* Everything checked: from here on the block changes as a whole. */
    kobot_block_seal(map->i2c_address, (uint8_t)start, data, len);
    if (values == VALUE_CLAMPED) {
        kobot_regfile_set_status(rf, map->flag_clamped, true);
        bump_counter(rf, map->off_err_clamped);
    }
    uint16_t status_clear = 0;
    bool clears_status = publish_block(rf, blk, first, data, start, len, &status_clear);
    if (blk->heartbeat) {
        rf->ms_since_command = 0;
        rf->timed_out = 0;
    }
    if (clears_status) {
        uint16_t clear = status_clear & rf->sticky_mask;
        if (clear) {
            kobot_regfile_set_status(rf, clear, false);
        }
    }
    if (rf->on_apply) {
        rf->on_apply(rf->ctx, blk, data);
    }
}

void kobot_regfile_stop(kobot_regfile_t *rf)
{
    finish_read(rf);
    if (rf->in_write && rf->write_len > 0) {
        uint32_t start = rf->write_start;
        uint32_t len = rf->write_len;
        rf->pointer = (uint8_t)(start + len);
        if (!rf->defer_apply) {
            apply_write(rf, rf->pending, start, len);
        } else if (!rf->handoff_ready) {
            /* Hand the bytes to kobot_regfile_service(): swap the buffers, nothing copied. */
            uint8_t *filled = rf->pending;
            rf->pending = rf->handoff;
            rf->handoff = filled;
            rf->handoff_start = start;
            rf->handoff_len = len;
            atomic_signal_fence(memory_order_release);
            rf->handoff_ready = 1;
        } else if (rf->handoff_dropped != 0xFFFFu) {
            rf->handoff_dropped++; /* the board has not taken the last one yet */
        }
    }
    rf->in_write = 0;
    rf->have_pointer = 0;
    rf->write_len = 0;
}

void kobot_regfile_defer_apply(kobot_regfile_t *rf)
{
    rf->defer_apply = 1;
}

bool kobot_regfile_service(kobot_regfile_t *rf)
{
    bool did = false;
    uint16_t dropped = rf->handoff_dropped;
    while (rf->dropped_seen != dropped) {
        rf->dropped_seen++;
        reject(rf, rf->map->flag_write_rejected);
        did = true;
    }
    if (rf->handoff_ready) {
        atomic_signal_fence(memory_order_acquire);
        apply_write(rf, rf->handoff, rf->handoff_start, rf->handoff_len);
        atomic_signal_fence(memory_order_release); /* done with the bytes before giving back */
        rf->handoff_ready = 0;
        did = true;
    }
    return did;
}

void kobot_regfile_abort(kobot_regfile_t *rf)
{
    finish_read(rf);
    rf->in_write = 0;
    rf->have_pointer = 0;
    rf->write_len = 0;
}

/* ------------------------------------------------------------------ board side */

bool kobot_regfile_device_write(kobot_regfile_t *rf, uint16_t offset, const void *data, size_t n)
{
    const kobot_map_t *map = rf->map;
    size_t end = (size_t)offset + n;
    if (end > map->map_size) {
        return false;
    }
    memcpy(rf->working + offset, data, n);
    for (unsigned b = 0; b < map->n_blocks; b++) {
        const kobot_block_desc_t *blk = &map->blocks[b];
        if (blk->writable && offset < blk->offset + blk->size && end > blk->offset) {
            /* The master's blocks have no separate published state: keep both in step. */
            fix_crc(map, rf->working, blk);
            uint8_t img = change_begin(rf);
            memcpy(rf->published[img] + blk->offset, rf->working + blk->offset, blk->size);
            commit_change(rf, img);
        }
    }
    return true;
}

bool kobot_regfile_device_read(const kobot_regfile_t *rf, uint16_t offset, void *out, size_t n)
{
    if ((size_t)offset + n > rf->map->map_size) {
        return false;
    }
    memcpy(out, rf->working + offset, n);
    return true;
}

void kobot_regfile_set_status(kobot_regfile_t *rf, uint16_t mask, bool on)
{
    uint8_t *status = rf->working + rf->map->off_status;
    uint16_t v = kobot_get_u16(status);
    kobot_put_u16(status, on ? (uint16_t)(v | mask) : (uint16_t)(v & ~mask));
}

void kobot_regfile_count(kobot_regfile_t *rf, uint8_t counter_offset)
{
    bump_counter(rf, counter_offset);
}

void kobot_regfile_tick(kobot_regfile_t *rf, uint32_t ms)
{
    const kobot_map_t *map = rf->map;
    uint32_t since = rf->ms_since_command + ms;
    rf->ms_since_command = since < rf->ms_since_command ? 0xFFFFFFFFu : since; /* saturate */
    uint16_t timeout_ms = kobot_get_u16(rf->working + map->off_command_timeout_ms);
    if (rf->ms_since_command >= timeout_ms) {
        if (!rf->timed_out) {
            const kobot_block_desc_t *cmd = &map->blocks[map->command_block];
            rf->timed_out = 1;
            bump_counter(rf, map->off_err_timeout);
            memcpy(rf->working + cmd->offset, map->reset_image + cmd->offset, cmd->size);
            uint8_t img = change_begin(rf);
            memcpy(rf->published[img] + cmd->offset, map->reset_image + cmd->offset, cmd->size);
            commit_change(rf, img);
            if (rf->on_timeout) {
                rf->on_timeout(rf->ctx);
            }
        }
        kobot_regfile_set_status(rf, map->flag_cmd_timeout, true);
    } else {
        kobot_regfile_set_status(rf, map->flag_cmd_timeout, false);
    }

    uint8_t *seq = rf->working + map->off_seq;
    kobot_put_u32(seq, kobot_get_u32(seq) + 1u);
    publish(rf);
}

void kobot_regfile_publish_now(kobot_regfile_t *rf)
{
    publish(rf);
}

/* Publish into a copy that neither the current read nor the last publish uses. */
static void publish(kobot_regfile_t *rf)
{
    const kobot_map_t *map = rf->map;
    uint8_t cur = rf->current;
    uint8_t reading = rf->reading;
    uint8_t next = (uint8_t)((cur + 1u) % 3u);
    if (next == reading) {
        next = (uint8_t)((next + 1u) % 3u);
    }
    uint8_t *img = rf->published[next];
    memcpy(img, rf->published[cur], map->map_size);
    for (unsigned b = 0; b < map->n_blocks; b++) {
        const kobot_block_desc_t *blk = &map->blocks[b];
        if (!blk->writable) {
            fix_crc(map, rf->working, blk);
            memcpy(img + blk->offset, rf->working + blk->offset, blk->size);
        }
    }
    commit_change(rf, next);
}

const uint8_t *kobot_regfile_published(const kobot_regfile_t *rf)
{
    return rf->published[rf->current];
}
