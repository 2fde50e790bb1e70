#include "dronecan_frame.h"

#include <string.h>

#define TAIL_START 0x80u
#define TAIL_END 0x40u
#define TAIL_TOGGLE 0x20u
#define TAIL_TID 0x1Fu
#define CRC_BYTES 2u

uint32_t dc_message_id(uint8_t priority, uint16_t data_type_id, uint8_t source_node_id)
{
    return ((uint32_t)(priority & DC_PRIORITY_MAX) << 24) | ((uint32_t)data_type_id << 8) |
           (uint32_t)(source_node_id & DC_NODE_ID_MAX);
}

uint8_t dc_id_priority(uint32_t id) { return (uint8_t)((id >> 24) & DC_PRIORITY_MAX); }
uint16_t dc_id_data_type(uint32_t id) { return (uint16_t)((id >> 8) & 0xFFFFu); }
uint8_t dc_id_source(uint32_t id) { return (uint8_t)(id & DC_NODE_ID_MAX); }
bool dc_id_is_service(uint32_t id) { return (id & 0x80u) != 0u; }

uint8_t dc_tail_byte(bool start, bool end, bool toggle, uint8_t transfer_id)
{
    return (uint8_t)((start ? TAIL_START : 0u) | (end ? TAIL_END : 0u) | (toggle ? TAIL_TOGGLE : 0u) |
                     (transfer_id & TAIL_TID));
}

uint16_t dc_crc16_add(uint16_t crc, const uint8_t *bytes, size_t len)
{
    for (size_t i = 0; i < len; i++) {
        crc = (uint16_t)(crc ^ ((uint16_t)bytes[i] << 8));
        for (unsigned bit = 0; bit < 8u; bit++) {
            crc = (crc & 0x8000u) != 0u ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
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
        out[0].data[len] = dc_tail_byte(true, true, false, transfer_id);
        out[0].len = (uint8_t)(len + 1u);
        return 1;
    }
    /* The CRC travels in front of the payload, so treat it as the stream's first bytes. */
    const uint16_t crc = dc_transfer_crc(signature, payload, len);
    const uint8_t crc_le[CRC_BYTES] = {(uint8_t)(crc & 0xFFu), (uint8_t)(crc >> 8)};
    const size_t stream_len = len + CRC_BYTES;
    size_t offset = 0;
    for (size_t f = 0; f < count; f++) {
        size_t chunk = stream_len - offset;
        if (chunk > DC_FRAME_CHUNK_MAX) {
            chunk = DC_FRAME_CHUNK_MAX;
        }
        for (size_t i = 0; i < chunk; i++) {
            const size_t at = offset + i;
            out[f].data[i] = at < CRC_BYTES ? crc_le[at] : payload[at - CRC_BYTES];
        }
        out[f].id = can_id;
        out[f].data[chunk] = dc_tail_byte(f == 0u, f + 1u == count, (f & 1u) != 0u, transfer_id);
        out[f].len = (uint8_t)(chunk + 1u);
        offset += chunk;
    }
    return (int)count;
}

void dc_rx_init(dc_rx *rx, uint64_t transfer_timeout_us)
{
    memset(rx, 0, sizeof *rx);
    rx->transfer_timeout_us = transfer_timeout_us;
}

static dc_rx_session *find_session(dc_rx *rx, uint8_t source, uint16_t data_type, uint8_t tid)
{
    for (size_t i = 0; i < DC_RX_SESSIONS; i++) {
        dc_rx_session *s = &rx->sessions[i];
        if (s->active && s->source_node_id == source && s->data_type_id == data_type && s->transfer_id == tid) {
            return s;
        }
    }
    return NULL;
}

static dc_rx_session *free_session(dc_rx *rx)
{
    for (size_t i = 0; i < DC_RX_SESSIONS; i++) {
        if (!rx->sessions[i].active) {
            return &rx->sessions[i];
        }
    }
    return NULL;
}

static void expire_sessions(dc_rx *rx, uint64_t now_us)
{
    for (size_t i = 0; i < DC_RX_SESSIONS; i++) {
        dc_rx_session *s = &rx->sessions[i];
        /* A clock that steps back must not expire everything, hence the first test. */
        if (s->active && now_us >= s->last_frame_us && now_us - s->last_frame_us > rx->transfer_timeout_us) {
            s->active = false;
        }
    }
}

static void fill_transfer(dc_transfer *out, uint64_t now_us, uint32_t id, uint8_t tid,
                          const uint8_t *payload, size_t len)
{
    out->timestamp_us = now_us;
    out->payload = payload;
    out->len = len;
    out->data_type_id = dc_id_data_type(id);
    out->source_node_id = dc_id_source(id);
    out->transfer_id = tid;
    out->priority = dc_id_priority(id);
}

int dc_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, uint64_t signature, dc_transfer *out)
{
    if (rx == NULL || frame == NULL || out == NULL || frame->len > DC_FRAME_DATA_MAX) {
        return DC_ERR_ARGUMENT;
    }
    if (frame->len == 0u) {
        return DC_ERR_EMPTY_FRAME;
    }
    if (dc_id_is_service(frame->id)) {
        return DC_ERR_NOT_MESSAGE;
    }
    expire_sessions(rx, now_us);

    const uint8_t tail = frame->data[frame->len - 1u];
    const bool start = (tail & TAIL_START) != 0u;
    const bool end = (tail & TAIL_END) != 0u;
    const uint8_t toggle = (tail & TAIL_TOGGLE) != 0u ? 1u : 0u;
    const uint8_t tid = tail & TAIL_TID;
    const size_t chunk = frame->len - 1u;
    const uint8_t source = dc_id_source(frame->id);
    const uint16_t data_type = dc_id_data_type(frame->id);
    dc_rx_session *s = find_session(rx, source, data_type, tid);

    if (start) {
        if (s != NULL) {
            s->active = false; /* a new start restarts the transfer with this key */
        }
        if (toggle != 0u) {
            return DC_ERR_WRONG_TOGGLE;
        }
        if (end) {
            memcpy(rx->single_payload, frame->data, chunk);
            fill_transfer(out, now_us, frame->id, tid, rx->single_payload, chunk);
            return DC_TRANSFER_DONE;
        }
        if (chunk <= CRC_BYTES) {
            return DC_ERR_SHORT_FRAME;
        }
        s = free_session(rx);
        if (s == NULL) {
            return DC_ERR_NO_SESSION;
        }
        s->active = true;
        s->source_node_id = source;
        s->data_type_id = data_type;
        s->transfer_id = tid;
        s->next_toggle = 1u;
        s->last_frame_us = now_us;
        s->crc = (uint16_t)(frame->data[0] | ((uint16_t)frame->data[1] << 8));
        s->len = (uint8_t)(chunk - CRC_BYTES); /* <= 5 < DC_RX_PAYLOAD_MAX */
        memcpy(s->payload, &frame->data[CRC_BYTES], s->len);
        return DC_OK;
    }

    if (s == NULL) {
        return DC_ERR_MISSED_START;
    }
    if (toggle != s->next_toggle) {
        s->active = false;
        return DC_ERR_WRONG_TOGGLE;
    }
    if ((size_t)s->len + chunk > DC_RX_PAYLOAD_MAX) {
        s->active = false;
        return DC_ERR_TOO_LONG;
    }
    memcpy(&s->payload[s->len], frame->data, chunk);
    s->len = (uint8_t)(s->len + chunk);
    s->next_toggle ^= 1u;
    s->last_frame_us = now_us;
    if (!end) {
        return DC_OK;
    }
    s->active = false; /* the slot is free again; its payload stays readable until the next call */
    if (dc_transfer_crc(signature, s->payload, s->len) != s->crc) {
        return DC_ERR_BAD_CRC;
    }
    fill_transfer(out, now_us, frame->id, tid, s->payload, s->len);
    return DC_TRANSFER_DONE;
}
