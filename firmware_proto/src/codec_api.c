#include "escfw_api.h"

#include <string.h>

uint32_t escfw_abi_version(void) { return ESCFW_ABI_VERSION; }
size_t escfw_sizeof_node(void) { return sizeof(esc_node); }
size_t escfw_sizeof_rx(void) { return sizeof(dc_rx); }

int32_t escfw_node_duty_raw(const esc_node *node) { return node->duty_raw; }
uint32_t escfw_node_error_count(const esc_node *node) { return node->error_count; }
int escfw_node_armed(const esc_node *node) { return node->armed ? 1 : 0; }
void escfw_node_counters(const esc_node *node, esc_node_counters *out) { *out = node->counters; }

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
    if (len < 0) {
        return len;
    }
    return dc_encode_transfer(dc_message_id(priority, ESC_RAW_COMMAND_ID, source_node_id), transfer_id,
                              ESC_RAW_COMMAND_SIGNATURE, payload, (size_t)len, out, capacity);
}

int escfw_signature(uint16_t data_type_id, uint64_t *signature)
{
    switch (data_type_id) {
    case ESC_RAW_COMMAND_ID: *signature = ESC_RAW_COMMAND_SIGNATURE; return 1;
    case ESC_STATUS_ID: *signature = ESC_STATUS_SIGNATURE; return 1;
    case NODE_STATUS_ID: *signature = NODE_STATUS_SIGNATURE; return 1;
    default: return 0;
    }
}

int escfw_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, uint8_t *payload_out, size_t *len_out)
{
    uint64_t signature = 0;
    if (rx == NULL || frame == NULL || payload_out == NULL || len_out == NULL ||
        !escfw_signature(dc_id_data_type(frame->id), &signature)) {
        return DC_ERR_ARGUMENT;
    }
    dc_transfer transfer;
    const int rc = dc_rx_accept(rx, now_us, frame, signature, &transfer);
    if (rc == DC_TRANSFER_DONE) {
        memcpy(payload_out, transfer.payload, transfer.len);
        *len_out = transfer.len;
    }
    return rc;
}

static void bench_commands(int16_t *cmd, size_t n, size_t i)
{
    for (size_t k = 0; k < n; k++) {
        cmd[k] = (int16_t)((int32_t)((i * 37u + k * 1013u) % 16383u) - 8191);
    }
}

uint32_t escfw_bench_encode(size_t iterations, size_t n)
{
    int16_t cmd[ESC_RAW_COMMAND_MAX_CMDS];
    dc_frame frames[8];
    uint32_t checksum = 0;
    n = n > ESC_RAW_COMMAND_MAX_CMDS ? ESC_RAW_COMMAND_MAX_CMDS : n;
    for (size_t i = 0; i < iterations; i++) {
        bench_commands(cmd, n, i);
        const int count = escfw_raw_command_to_frames(cmd, n, 16u, 10u, (uint8_t)(i % 32u), frames, 8u);
        checksum += (uint32_t)count + frames[0].data[0];
    }
    return checksum;
}

uint32_t escfw_bench_decode(size_t iterations, size_t n)
{
    int16_t cmd[ESC_RAW_COMMAND_MAX_CMDS];
    dc_frame frames[8];
    dc_rx rx;
    uint32_t checksum = 0;
    n = n > ESC_RAW_COMMAND_MAX_CMDS ? ESC_RAW_COMMAND_MAX_CMDS : n;
    dc_rx_init(&rx, 1000000u);
    bench_commands(cmd, n, 0u);
    const int count = escfw_raw_command_to_frames(cmd, n, 16u, 10u, 0u, frames, 8u);
    for (size_t i = 0; i < iterations && count > 0; i++) {
        for (int f = 0; f < count; f++) {
            dc_transfer transfer;
            if (dc_rx_accept(&rx, (uint64_t)i, &frames[f], ESC_RAW_COMMAND_SIGNATURE, &transfer) ==
                DC_TRANSFER_DONE) {
                esc_raw_command msg;
                (void)esc_raw_command_decode(transfer.payload, transfer.len, &msg);
                checksum += (uint32_t)msg.cmd[0] + msg.len;
            }
        }
    }
    return checksum;
}
