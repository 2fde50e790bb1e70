#include "esc_messages.h"

#include <stdbool.h>
#include <string.h>

#include "f16.h"

#define STATUS_RPM_MIN (-131072) /* int18 */
#define STATUS_RPM_MAX 131071

/* UAVCAN v0 bit order: a value is cut into little-endian bytes; each byte (the last one
 * only `bits % 8` wide) goes into the stream most significant bit first. This matches
 * libcanard's canardEncodeScalar/canardDecodeScalar. Each piece of at most 8 bits lands
 * in at most two stream bytes. `buf` must be zeroed beforehand. */
static void put_bits(uint8_t *buf, size_t *offset, uint64_t value, unsigned bits)
{
    for (unsigned done = 0; done < bits; done += 8u) {
        const unsigned width = bits - done < 8u ? bits - done : 8u;
        const unsigned piece = (unsigned)((value >> done) & ((1u << width) - 1u));
        const size_t at = *offset / 8u;
        const unsigned used = (unsigned)(*offset % 8u); /* bits already taken in buf[at] */
        /* Left-align the piece in a 16-bit window starting at buf[at]. */
        const unsigned window = piece << (16u - used - width);
        buf[at] = (uint8_t)(buf[at] | (window >> 8));
        if (used + width > 8u) {
            buf[at + 1u] = (uint8_t)(buf[at + 1u] | (window & 0xFFu));
        }
        *offset += width;
    }
}

static uint64_t get_bits(const uint8_t *buf, size_t *offset, unsigned bits)
{
    uint64_t value = 0;
    for (unsigned done = 0; done < bits; done += 8u) {
        const unsigned width = bits - done < 8u ? bits - done : 8u;
        const size_t at = *offset / 8u;
        const unsigned used = (unsigned)(*offset % 8u);
        /* Never read past the piece's last byte: the payload may end there. */
        const unsigned window = ((unsigned)buf[at] << 8) | (used + width > 8u ? (unsigned)buf[at + 1u] : 0u);
        value |= (uint64_t)((window >> (16u - used - width)) & ((1u << width) - 1u)) << done;
        *offset += width;
    }
    return value;
}

static int64_t sign_extend(uint64_t value, unsigned bits)
{
    const uint64_t sign = 1ull << (bits - 1u);
    return (int64_t)((value ^ sign)) - (int64_t)sign;
}

static int64_t clamp(int64_t v, int64_t lo, int64_t hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Two's complement bits of a (clamped) signed value, in an unsigned type without UB. */
static uint64_t signed_bits(int64_t v, unsigned bits)
{
    return (uint64_t)v & ((1ull << bits) - 1u);
}

static bool raw_command_length_ok(size_t len)
{
    /* Tail array: the items fill the payload but for the last byte's padding (< 8 bits). */
    return len <= ESC_RAW_COMMAND_MAX_BYTES && (8u * len) % 14u < 8u;
}
static bool esc_status_length_ok(size_t len) { return len == ESC_STATUS_BYTES; }
static bool node_status_length_ok(size_t len) { return len == NODE_STATUS_BYTES; }

const dc_data_type esc_raw_command_type = {ESC_RAW_COMMAND_ID, ESC_RAW_COMMAND_MAX_BYTES,
                                           ESC_RAW_COMMAND_SIGNATURE, raw_command_length_ok};
const dc_data_type esc_status_type = {ESC_STATUS_ID, ESC_STATUS_BYTES, ESC_STATUS_SIGNATURE,
                                      esc_status_length_ok};
const dc_data_type node_status_type = {NODE_STATUS_ID, NODE_STATUS_BYTES, NODE_STATUS_SIGNATURE,
                                       node_status_length_ok};

/* DSDL's saturated float16 cast; comparisons with NaN are false, so NaN passes. */
static uint16_t f16_saturated(float value)
{
    if (value > FLOAT16_MAX) {
        value = FLOAT16_MAX;
    } else if (value < -FLOAT16_MAX) {
        value = -FLOAT16_MAX;
    }
    return f16_from_f32(value);
}

static size_t bytes_for_bits(size_t bits) { return (bits + 7u) / 8u; }

int esc_raw_command_encode(const esc_raw_command *msg, uint8_t *buf, size_t capacity)
{
    if (msg == NULL || buf == NULL || msg->len > ESC_RAW_COMMAND_MAX_CMDS) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    const size_t len = bytes_for_bits(14u * (size_t)msg->len);
    if (capacity < len) {
        return ESC_MSG_ERR_LENGTH;
    }
    memset(buf, 0, len);
    size_t offset = 0;
    for (size_t i = 0; i < msg->len; i++) {
        put_bits(buf, &offset, signed_bits(clamp(msg->cmd[i], ESC_CMD_MIN, ESC_CMD_MAX), 14u), 14u);
    }
    return (int)len;
}

int esc_raw_command_decode(const uint8_t *buf, size_t len, esc_raw_command *out)
{
    if ((buf == NULL && len > 0u) || out == NULL) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    if (!raw_command_length_ok(len)) {
        return ESC_MSG_ERR_LENGTH;
    }
    /* Tail array optimisation: the element count is whatever fits in the payload. */
    const size_t count = (len * 8u) / 14u;
    size_t offset = 0;
    for (size_t i = 0; i < count; i++) {
        out->cmd[i] = (int16_t)sign_extend(get_bits(buf, &offset, 14u), 14u);
    }
    out->len = (uint8_t)count;
    return ESC_MSG_OK;
}

int esc_status_encode(const esc_status *msg, uint8_t *buf, size_t capacity)
{
    if (msg == NULL || buf == NULL) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    if (capacity < ESC_STATUS_BYTES) {
        return ESC_MSG_ERR_LENGTH;
    }
    memset(buf, 0, ESC_STATUS_BYTES);
    size_t offset = 0;
    put_bits(buf, &offset, msg->error_count, 32u);
    put_bits(buf, &offset, f16_saturated(msg->voltage_v), 16u);
    put_bits(buf, &offset, f16_saturated(msg->current_a), 16u);
    put_bits(buf, &offset, f16_saturated(msg->temperature_k), 16u);
    put_bits(buf, &offset, signed_bits(clamp(msg->rpm, STATUS_RPM_MIN, STATUS_RPM_MAX), 18u), 18u);
    put_bits(buf, &offset, (uint64_t)clamp(msg->power_rating_pct, 0, 127), 7u);
    put_bits(buf, &offset, (uint64_t)clamp(msg->esc_index, 0, 31), 5u);
    return (int)ESC_STATUS_BYTES;
}

int esc_status_decode(const uint8_t *buf, size_t len, esc_status *out)
{
    if (buf == NULL || out == NULL) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    if (!esc_status_length_ok(len)) {
        return ESC_MSG_ERR_LENGTH;
    }
    size_t offset = 0;
    out->error_count = (uint32_t)get_bits(buf, &offset, 32u);
    out->voltage_v = f16_to_f32((uint16_t)get_bits(buf, &offset, 16u));
    out->current_a = f16_to_f32((uint16_t)get_bits(buf, &offset, 16u));
    out->temperature_k = f16_to_f32((uint16_t)get_bits(buf, &offset, 16u));
    out->rpm = (int32_t)sign_extend(get_bits(buf, &offset, 18u), 18u);
    out->power_rating_pct = (uint8_t)get_bits(buf, &offset, 7u);
    out->esc_index = (uint8_t)get_bits(buf, &offset, 5u);
    return ESC_MSG_OK;
}

int node_status_encode(const node_status *msg, uint8_t *buf, size_t capacity)
{
    if (msg == NULL || buf == NULL) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    if (capacity < NODE_STATUS_BYTES) {
        return ESC_MSG_ERR_LENGTH;
    }
    memset(buf, 0, NODE_STATUS_BYTES);
    size_t offset = 0;
    put_bits(buf, &offset, msg->uptime_sec, 32u);
    put_bits(buf, &offset, (uint64_t)clamp(msg->health, 0, 3), 2u);
    put_bits(buf, &offset, (uint64_t)clamp(msg->mode, 0, 7), 3u);
    put_bits(buf, &offset, (uint64_t)clamp(msg->sub_mode, 0, 7), 3u);
    put_bits(buf, &offset, msg->vendor_specific_status_code, 16u);
    return (int)NODE_STATUS_BYTES;
}

int node_status_decode(const uint8_t *buf, size_t len, node_status *out)
{
    if (buf == NULL || out == NULL) {
        return ESC_MSG_ERR_ARGUMENT;
    }
    if (!node_status_length_ok(len)) {
        return ESC_MSG_ERR_LENGTH;
    }
    size_t offset = 0;
    out->uptime_sec = (uint32_t)get_bits(buf, &offset, 32u);
    out->health = (uint8_t)get_bits(buf, &offset, 2u);
    out->mode = (uint8_t)get_bits(buf, &offset, 3u);
    out->sub_mode = (uint8_t)get_bits(buf, &offset, 3u);
    out->vendor_specific_status_code = (uint16_t)get_bits(buf, &offset, 16u);
    return ESC_MSG_OK;
}
