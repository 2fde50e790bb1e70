/* libFuzzer entry point, built only where clang is installed (`make fuzz-libfuzzer`; not
 * on this project's CI machines, which have gcc alone: there tests/fuzz_frames.c runs).
 * The input is a sequence of 15-byte records: time step (2 bytes, us), CAN ID (4, with
 * the DC_CAN_FRAME_* flags), length (1), data (8). Every record goes to a receiver of
 * all three types and to an ESC node; the node is polled after each record. */
#include <string.h>

#include "dronecan_frame.h"
#include "esc_messages.h"
#include "esc_node.h"

#define RECORD_BYTES 15u

static void telemetry(void *user, int32_t duty_raw, esc_telemetry *out)
{
    (void)user;
    out->voltage_v = 16.0f;
    out->current_a = (float)duty_raw * 0.01f;
    out->temperature_k = 300.0f;
    out->rpm = duty_raw * 50;
}

static void set_duty(void *user, int32_t duty_raw)
{
    (void)user;
    (void)duty_raw;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const dc_data_type *const types[] = {&esc_raw_command_type, &esc_status_type, &node_status_type};
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    static dc_rx rx;
    static dc_rx_session sessions[DC_RX_SESSIONS_FOR(3u)];
    static esc_node node;
    const esc_hardware hw = {telemetry, set_duty};
    const esc_node_config cfg = esc_node_default_config(3u, 1u);
    (void)dc_rx_init(&rx, 40u, types, 3u, known, 3u, sessions, DC_RX_SESSIONS_FOR(3u));
    (void)esc_node_init(&node, &cfg, &hw, NULL, 0u);
    uint64_t now_us = 0;
    for (size_t at = 0; at + RECORD_BYTES <= size; at += RECORD_BYTES) {
        const uint8_t *r = &data[at];
        now_us += (uint64_t)r[0] | ((uint64_t)r[1] << 8);
        dc_frame f;
        f.id = (uint32_t)r[2] | ((uint32_t)r[3] << 8) | ((uint32_t)r[4] << 16) | ((uint32_t)r[5] << 24);
        f.len = r[6];
        memcpy(f.data, &r[7], DC_FRAME_DATA_MAX);
        dc_transfer t;
        (void)dc_rx_accept(&rx, now_us, &f, &t);
        (void)esc_node_on_frame(&node, now_us, &f);
        dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
        (void)esc_node_poll(&node, now_us, out, ESC_NODE_MAX_FRAMES_PER_POLL);
    }
    return 0;
}
