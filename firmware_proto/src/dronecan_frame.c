#include "dronecan_frame.h"

#include <string.h>

#define TAIL_START 0x80u
#define TAIL_END 0x40u
#define TAIL_TOGGLE 0x20u
#define TAIL_TID 0x1Fu
#define CRC_BYTES 2u
#define ID_SERVICE 0x80u

const char *const dc_rx_counter_names[] = {
    "transfers", "not_extended", "empty_frame", "service", "anonymous",
    "own_node", "unknown_type", "not_subscribed", "missing_start", "unexpected_start",
    "bad_toggle", "bad_length", "oversize", "bad_crc", "timeout",
};

uint32_t dc_message_id(uint8_t priority, uint16_t data_type_id, uint8_t source_node_id)
{
    return DC_CAN_FRAME_EFF | ((uint32_t)(priority & DC_PRIORITY_MAX) << 24) | ((uint32_t)data_type_id << 8) |
           (uint32_t)(source_node_id & DC_NODE_ID_MAX);
}

uint16_t dc_crc16_add(uint16_t crc, const uint8_t *bytes, size_t len)
{
    for (size_t i = 0; i < len; i++) {
        uint32_t c = (uint32_t)crc ^ ((uint32_t)bytes[i] << 8);
        for (unsigned bit = 0; bit < 8u; bit++) {
            c = (c & 0x8000u) != 0u ? (c << 1) ^ 0x1021u : c << 1;
        }
        crc = (uint16_t)(c & 0xFFFFu);
    }
    return crc;
}

uint16_t dc_transfer_crc(uint64_t signature, const uint8_t *payload, size_t len)
{
    uint8_t signature_le[8];
    for (unsigned i = 0; i < 8u; i++) {
        signature_le[i] = (uint8_t)(signature >> (8u * i));
    }
    return dc_crc16_add(dc_crc16_add(0xFFFFu, signature_le, sizeof signature_le), payload, len);
}

size_t dc_frame_count(size_t len)
{
    if (len <= DC_FRAME_CHUNK_MAX) {
        return 1u;
    }
    return (len + CRC_BYTES + DC_FRAME_CHUNK_MAX - 1u) / DC_FRAME_CHUNK_MAX;
}

static uint8_t tail_byte(bool start, bool end, bool toggle, uint8_t transfer_id)
{
    return (uint8_t)((start ? TAIL_START : 0u) | (end ? TAIL_END : 0u) | (toggle ? TAIL_TOGGLE : 0u) |
                     (transfer_id & TAIL_TID));
}

int dc_encode_transfer(uint32_t can_id, uint8_t transfer_id, uint64_t signature,
                       const uint8_t *payload, size_t len, dc_frame *out, size_t capacity)
{
    if (out == NULL || (payload == NULL && len > 0u)) {
        return DC_ERR_ARGUMENT;
    }
    const size_t count = dc_frame_count(len);
    if (capacity < count) {
        return DC_ERR_CAPACITY;
    }
    if (count == 1u) {
        out[0].id = can_id;
        if (len > 0u) {
            memcpy(out[0].data, payload, len);
        }
        out[0].data[len] = tail_byte(true, true, false, transfer_id);
        out[0].len = (uint8_t)(len + 1u);
        return 1;
    }
    /* The CRC travels in front of the payload: treat it as the stream's first two bytes. */
    const uint16_t crc = dc_transfer_crc(signature, payload, len);
    const uint8_t crc_le[CRC_BYTES] = {(uint8_t)(crc & 0xFFu), (uint8_t)(crc >> 8)};
    const size_t stream_len = len + CRC_BYTES;
    size_t offset = 0;
    for (size_t f = 0; f < count; f++) {
        const size_t left = stream_len - offset;
        const size_t chunk = left < DC_FRAME_CHUNK_MAX ? left : DC_FRAME_CHUNK_MAX;
        for (size_t i = 0; i < chunk; i++) {
            const size_t at = offset + i;
            out[f].data[i] = at < CRC_BYTES ? crc_le[at] : payload[at - CRC_BYTES];
        }
        out[f].id = can_id;
        out[f].data[chunk] = tail_byte(f == 0u, f + 1u == count, (f & 1u) != 0u, transfer_id);
        out[f].len = (uint8_t)(chunk + 1u);
        offset += chunk;
    }
    return (int)count;
}

int dc_rx_init(dc_rx *rx, uint8_t own_node_id, const dc_data_type *const *subscriptions,
               size_t subscription_count, const uint16_t *known_ids, size_t known_count,
               dc_rx_session *sessions, size_t session_capacity)
{
    if (rx == NULL || subscription_count > DC_RX_MAX_SUBSCRIPTIONS || known_count > DC_RX_MAX_KNOWN ||
        (subscriptions == NULL && subscription_count > 0u) || (known_ids == NULL && known_count > 0u) ||
        (sessions == NULL && subscription_count > 0u) || session_capacity < DC_RX_SESSIONS_FOR(subscription_count)) {
        return DC_ERR_ARGUMENT;
    }
    for (size_t i = 0; i < subscription_count; i++) {
        if (subscriptions[i] == NULL || subscriptions[i]->length_ok == NULL ||
            subscriptions[i]->max_payload_bytes > DC_RX_PAYLOAD_MAX) {
            return DC_ERR_ARGUMENT;
        }
    }
    memset(rx, 0, sizeof *rx);
    if (subscription_count > 0u) {
        memset(sessions, 0, DC_RX_SESSIONS_FOR(subscription_count) * sizeof sessions[0]);
    }
    rx->sessions = sessions;
    rx->own_node_id = own_node_id;
    rx->subscription_count = (uint8_t)subscription_count;
    for (size_t i = 0; i < subscription_count; i++) {
        rx->subscriptions[i] = subscriptions[i];
    }
    rx->known_count = (uint8_t)known_count;
    for (size_t i = 0; i < known_count; i++) {
        rx->known_ids[i] = known_ids[i];
    }
    return DC_OK;
}

static bool started_before(uint64_t now_us, uint64_t start_us)
{
    /* A clock that steps back never expires anything (the difference would be negative). */
    return now_us > start_us && now_us - start_us > DC_TRANSFER_TIMEOUT_US;
}

static void end_session(dc_rx *rx, dc_rx_session *s)
{
    s->active = false;
    rx->active_sessions--;
}

void dc_rx_expire(dc_rx *rx, uint64_t now_us)
{
    const size_t count = DC_RX_SESSIONS_FOR((size_t)rx->subscription_count);
    for (size_t i = 0; i < count && rx->active_sessions > 0u; i++) {
        dc_rx_session *s = &rx->sessions[i];
        if (s->active && started_before(now_us, s->start_us)) {
            end_session(rx, s);
            rx->counters.timeout++;
        }
    }
}

static int drop(uint32_t *counter)
{
    (*counter)++;
    return DC_ERR_DROPPED;
}

static bool is_known(const dc_rx *rx, uint16_t data_type_id)
{
    for (size_t i = 0; i < rx->known_count; i++) {
        if (rx->known_ids[i] == data_type_id) {
            return true;
        }
    }
    return false;
}

/* A completed payload: check its length for the type, count and hand it out. */
static int deliver(dc_rx *rx, const dc_data_type *type, uint64_t start_us, uint8_t priority, uint8_t source,
                   uint8_t tid, const uint8_t *payload, size_t len, dc_transfer *out)
{
    if (len > type->max_payload_bytes) {
        return drop(&rx->counters.oversize);
    }
    if (!type->length_ok(len)) {
        return drop(&rx->counters.bad_length);
    }
    rx->counters.transfers++;
    out->start_us = start_us;
    out->payload = payload;
    out->len = len;
    out->data_type_id = type->data_type_id;
    out->source_node_id = source;
    out->transfer_id = tid;
    out->priority = priority;
    return DC_TRANSFER_DONE;
}

static int accept_start(dc_rx *rx, const dc_data_type *type, dc_rx_session *s, uint64_t now_us,
                        const dc_frame *frame, dc_transfer *out)
{
    const uint8_t tail = frame->data[frame->len - 1u];
    const uint8_t priority = (uint8_t)((frame->id >> 24) & DC_PRIORITY_MAX);
    const uint8_t source = (uint8_t)(frame->id & DC_NODE_ID_MAX);
    if (s->active) {
        end_session(rx, s);
        rx->counters.unexpected_start++; /* counted, then the new start is taken on its merits */
    }
    if ((tail & TAIL_TOGGLE) != 0u) {
        return drop(&rx->counters.bad_toggle);
    }
    if ((tail & TAIL_END) != 0u) {
        const size_t len = frame->len - 1u;
        memcpy(rx->single_payload, frame->data, len);
        return deliver(rx, type, now_us, priority, source, tail & TAIL_TID, rx->single_payload, len, out);
    }
    if (frame->len != DC_FRAME_DATA_MAX) {
        return drop(&rx->counters.bad_length);
    }
    s->active = true;
    rx->active_sessions++;
    s->start_us = now_us;
    s->crc = (uint16_t)(frame->data[0] | ((uint16_t)frame->data[1] << 8));
    s->transfer_id = tail & TAIL_TID;
    s->next_toggle = TAIL_TOGGLE;
    s->priority = priority;
    s->len = (uint8_t)(DC_FRAME_CHUNK_MAX - CRC_BYTES);
    memcpy(s->payload, &frame->data[CRC_BYTES], s->len);
    return DC_OK;
}

static int accept_continuation(dc_rx *rx, const dc_data_type *type, dc_rx_session *s, const dc_frame *frame,
                               dc_transfer *out)
{
    const uint8_t tail = frame->data[frame->len - 1u];
    const bool end = (tail & TAIL_END) != 0u;
    if (!s->active || s->transfer_id != (tail & TAIL_TID)) {
        return drop(&rx->counters.missing_start); /* a transfer in progress is kept */
    }
    if ((tail & TAIL_TOGGLE) != s->next_toggle) {
        end_session(rx, s);
        return drop(&rx->counters.bad_toggle);
    }
    if (!end && frame->len != DC_FRAME_DATA_MAX) {
        end_session(rx, s);
        return drop(&rx->counters.bad_length);
    }
    const size_t chunk = frame->len - 1u;
    if (s->len + chunk > type->max_payload_bytes) {
        end_session(rx, s);
        return drop(&rx->counters.oversize);
    }
    memcpy(&s->payload[s->len], frame->data, chunk);
    s->len = (uint8_t)(s->len + chunk);
    if (!end) {
        s->next_toggle ^= TAIL_TOGGLE;
        return DC_OK;
    }
    end_session(rx, s); /* the slot is free; its payload stays readable until the next call */
    if (dc_transfer_crc(type->signature, s->payload, s->len) != s->crc) {
        return drop(&rx->counters.bad_crc);
    }
    return deliver(rx, type, s->start_us, s->priority, (uint8_t)(frame->id & DC_NODE_ID_MAX), s->transfer_id,
                   s->payload, s->len, out);
}

int dc_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, dc_transfer *out)
{
    if (rx == NULL || frame == NULL || out == NULL) {
        return DC_ERR_ARGUMENT;
    }
    if ((frame->id & (DC_CAN_FRAME_RTR | DC_CAN_FRAME_ERR)) != 0u || (frame->id & DC_CAN_FRAME_EFF) == 0u) {
        return drop(&rx->counters.not_extended);
    }
    if (frame->len == 0u) {
        return drop(&rx->counters.empty_frame);
    }
    if (frame->len > DC_FRAME_DATA_MAX) {
        return drop(&rx->counters.bad_length); /* a CAN FD frame: DroneCAN here is classic CAN */
    }
    const uint32_t ident = frame->id & DC_CAN_EXT_ID_MASK;
    const uint8_t source = (uint8_t)(ident & DC_NODE_ID_MAX);
    if ((ident & ID_SERVICE) != 0u) {
        rx->counters.service++;
        return DC_OK;
    }
    if (source == 0u) {
        rx->counters.anonymous++;
        return DC_OK;
    }
    if (source == rx->own_node_id) {
        return drop(&rx->counters.own_node);
    }
    const uint16_t data_type_id = (uint16_t)((ident >> 8) & 0xFFFFu);
    size_t t = 0;
    while (t < rx->subscription_count && rx->subscriptions[t]->data_type_id != data_type_id) {
        t++;
    }
    if (t == rx->subscription_count) {
        if (is_known(rx, data_type_id)) {
            rx->counters.not_subscribed++;
            return DC_OK;
        }
        return drop(&rx->counters.unknown_type);
    }
    const dc_data_type *type = rx->subscriptions[t];
    dc_rx_session *s = &rx->sessions[t * DC_NODE_ID_MAX + source - 1u];
    if (s->active && started_before(now_us, s->start_us)) {
        end_session(rx, s);
        rx->counters.timeout++; /* then the frame is judged as if nothing were in progress */
    }
    if ((frame->data[frame->len - 1u] & TAIL_START) != 0u) {
        return accept_start(rx, type, s, now_us, frame, out);
    }
    return accept_continuation(rx, type, s, frame, out);
}
