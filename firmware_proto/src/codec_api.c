#include "escfw_api.h"

#include <string.h>

uint32_t escfw_abi_version(void) { return ESCFW_ABI_VERSION; }
void escfw_layout(size_t out[5])
{
    out[0] = sizeof(dc_frame);
    out[1] = sizeof(esc_node_config);
    out[2] = sizeof(esc_telemetry);
    out[3] = sizeof(escfw_transfer);
    out[4] = sizeof(esc_hardware);
}

size_t escfw_sizeof_node(void) { return sizeof(esc_node); }
size_t escfw_sizeof_receiver(void) { return sizeof(escfw_receiver); }

size_t escfw_counter_count(void) { return DC_RX_COUNTER_COUNT + ESC_NODE_COUNTER_COUNT; }
size_t escfw_rx_counter_count(void) { return DC_RX_COUNTER_COUNT; }

const char *escfw_counter_name(size_t index)
{
    if (index < DC_RX_COUNTER_COUNT) {
        return dc_rx_counter_names[index];
    }
    if (index < escfw_counter_count()) {
        return esc_node_counter_names[index - DC_RX_COUNTER_COUNT];
    }
    return NULL;
}

void escfw_rx_counters(const escfw_receiver *r, uint32_t *out) { memcpy(out, &r->rx.counters, sizeof r->rx.counters); }

void escfw_node_counters(const esc_node *node, uint32_t *out)
{
    memcpy(out, &node->rx.counters, sizeof node->rx.counters);
    memcpy(&out[DC_RX_COUNTER_COUNT], &node->counters, sizeof node->counters);
}

int32_t escfw_node_duty_raw(const esc_node *node) { return node->duty_raw; }
int escfw_node_armed(const esc_node *node) { return node->armed ? 1 : 0; }

static dc_frame frame_of(uint32_t id, const uint8_t *data, size_t len)
{
    dc_frame frame;
    frame.id = id;
    frame.len = (uint8_t)(len > 255u ? 255u : len);
    memset(frame.data, 0, sizeof frame.data);
    if (data != NULL && len <= DC_FRAME_DATA_MAX) {
        memcpy(frame.data, data, len);
    }
    return frame;
}

int escfw_node_on_frame(esc_node *node, uint64_t now_us, uint32_t id, const uint8_t *data, size_t len)
{
    const dc_frame frame = frame_of(id, data, len);
    return esc_node_on_frame(node, now_us, &frame);
}

static int valid_nodes(esc_node *const *nodes, size_t n_nodes)
{
    if ((nodes == NULL && n_nodes > 0u) || n_nodes > ESCFW_BATCH_MAX_NODES) {
        return 0;
    }
    for (size_t i = 0; i < n_nodes; i++) {
        if (nodes[i] == NULL) {
            return 0;
        }
    }
    return 1;
}

int escfw_nodes_on_frames(esc_node *const *nodes, size_t n_nodes, uint64_t now_us, const dc_frame *frames,
                          size_t n_frames)
{
    if (!valid_nodes(nodes, n_nodes) || (frames == NULL && n_frames > 0u)) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    for (size_t f = 0; f < n_frames; f++) {
        dc_frame frame = frames[f];
        if (frame.len > DC_FRAME_DATA_MAX) { /* as frame_of: a length too long for classic CAN carries no data */
            memset(frame.data, 0, sizeof frame.data);
        }
        for (size_t i = 0; i < n_nodes; i++) {
            (void)esc_node_on_frame(nodes[i], now_us, &frame); /* cannot fail: arguments checked */
        }
    }
    return ESC_NODE_OK;
}

int escfw_nodes_poll(esc_node *const *nodes, size_t n_nodes, uint64_t now_us, dc_frame *out, size_t capacity,
                     uint8_t *counts, int32_t *duties)
{
    if (!valid_nodes(nodes, n_nodes) || ((out == NULL || counts == NULL || duties == NULL) && n_nodes > 0u)) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    if (capacity / ESC_NODE_MAX_FRAMES_PER_POLL < n_nodes) {
        return ESC_NODE_ERR_CAPACITY;
    }
    size_t total = 0;
    for (size_t i = 0; i < n_nodes; i++) {
        const int n = esc_node_poll(nodes[i], now_us, &out[total], capacity - total);
        counts[i] = (uint8_t)(n > 0 ? n : 0); /* n < 0 cannot happen: capacity and arguments checked */
        total += (size_t)counts[i];
        duties[i] = nodes[i]->duty_raw;
    }
    return (int)total;
}

void escfw_ignore_duty(void *user, int32_t duty_raw)
{
    (void)user;
    (void)duty_raw;
}

static const dc_data_type *known_type(uint16_t data_type_id)
{
    switch (data_type_id) {
    case ESC_RAW_COMMAND_ID: return &esc_raw_command_type;
    case ESC_STATUS_ID: return &esc_status_type;
    case NODE_STATUS_ID: return &node_status_type;
    default: return NULL;
    }
}

int escfw_rx_init(escfw_receiver *r, uint8_t own_node_id, const uint16_t *subscribed_ids, size_t count)
{
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    const dc_data_type *types[DC_RX_MAX_SUBSCRIPTIONS];
    if (r == NULL || count > DC_RX_MAX_SUBSCRIPTIONS || (subscribed_ids == NULL && count > 0u)) {
        return DC_ERR_ARGUMENT;
    }
    for (size_t i = 0; i < count; i++) {
        types[i] = known_type(subscribed_ids[i]);
        if (types[i] == NULL) {
            return DC_ERR_ARGUMENT;
        }
    }
    return dc_rx_init(&r->rx, own_node_id, types, count, known, sizeof known / sizeof known[0], r->sessions,
                      sizeof r->sessions / sizeof r->sessions[0]);
}

void escfw_rx_expire(escfw_receiver *r, uint64_t now_us) { dc_rx_expire(&r->rx, now_us); }

int escfw_rx_accept(escfw_receiver *r, uint64_t now_us, uint32_t id, const uint8_t *data, size_t len,
                    escfw_transfer *out)
{
    if (r == NULL || out == NULL) {
        return DC_ERR_ARGUMENT;
    }
    const dc_frame frame = frame_of(id, data, len);
    dc_transfer transfer;
    const int rc = dc_rx_accept(&r->rx, now_us, &frame, &transfer);
    if (rc == DC_TRANSFER_DONE) {
        out->start_us = transfer.start_us;
        out->data_type_id = transfer.data_type_id;
        out->source_node_id = transfer.source_node_id;
        out->transfer_id = transfer.transfer_id;
        out->priority = transfer.priority;
        out->len = (uint8_t)transfer.len;
        memcpy(out->payload, transfer.payload, transfer.len);
    }
    return rc;
}

int escfw_raw_command_to_frames(const int16_t *cmd, size_t n, uint8_t priority, uint8_t source_node_id,
                                uint8_t transfer_id, dc_frame *out, size_t capacity)
{
    if ((cmd == NULL && n > 0u) || n > ESC_RAW_COMMAND_MAX_CMDS) {
        return DC_ERR_ARGUMENT;
    }
    esc_raw_command msg;
    msg.len = (uint8_t)n;
    if (n > 0u) {
        memcpy(msg.cmd, cmd, n * sizeof cmd[0]);
    }
    uint8_t payload[ESC_RAW_COMMAND_MAX_BYTES];
    const int len = esc_raw_command_encode(&msg, payload, sizeof payload);
    return dc_encode_transfer(dc_message_id(priority, ESC_RAW_COMMAND_ID, source_node_id), transfer_id,
                              ESC_RAW_COMMAND_SIGNATURE, payload, (size_t)len, out, capacity);
}

#define BENCH_SOURCE 10u
#define BENCH_FRAMES 6u /* 20 commands: 35 bytes + CRC = 6 frames */

static void bench_commands(int16_t *cmd, size_t n, size_t i)
{
    for (size_t k = 0; k < n; k++) {
        cmd[k] = (int16_t)((int32_t)((i * 37u + k * 1013u) % 16383u) - 8191);
    }
}

uint32_t escfw_bench_encode(size_t iterations, size_t n)
{
    int16_t cmd[ESC_RAW_COMMAND_MAX_CMDS];
    dc_frame frames[BENCH_FRAMES];
    uint32_t checksum = 0;
    n = n > ESC_RAW_COMMAND_MAX_CMDS ? ESC_RAW_COMMAND_MAX_CMDS : n;
    for (size_t i = 0; i < iterations; i++) {
        bench_commands(cmd, n, i);
        const int count = escfw_raw_command_to_frames(cmd, n, ESC_NODE_PRIORITY, BENCH_SOURCE,
                                                      (uint8_t)(i % DC_TRANSFER_ID_MODULO), frames, BENCH_FRAMES);
        checksum += (uint32_t)count + frames[0].data[0];
    }
    return checksum;
}

uint32_t escfw_bench_decode(size_t iterations, size_t n)
{
    static const dc_data_type *const subscriptions[] = {&esc_raw_command_type};
    int16_t cmd[ESC_RAW_COMMAND_MAX_CMDS];
    dc_frame frames[BENCH_FRAMES];
    dc_rx rx;
    dc_rx_session sessions[DC_RX_SESSIONS_FOR(1u)];
    uint32_t checksum = 0;
    n = n > ESC_RAW_COMMAND_MAX_CMDS ? ESC_RAW_COMMAND_MAX_CMDS : n;
    (void)dc_rx_init(&rx, 0u, subscriptions, 1u, NULL, 0u, sessions, DC_RX_SESSIONS_FOR(1u));
    bench_commands(cmd, n, 0u);
    const int count = escfw_raw_command_to_frames(cmd, n, ESC_NODE_PRIORITY, BENCH_SOURCE, 0u, frames, BENCH_FRAMES);
    for (size_t i = 0; i < iterations; i++) {
        for (int f = 0; f < count; f++) {
            dc_transfer transfer;
            if (dc_rx_accept(&rx, (uint64_t)i, &frames[f], &transfer) == DC_TRANSFER_DONE) {
                esc_raw_command msg;
                (void)esc_raw_command_decode(transfer.payload, transfer.len, &msg);
                checksum += msg.len + (msg.len > 0u ? (uint32_t)msg.cmd[0] : 0u);
            }
        }
    }
    return checksum;
}
