#include "esc_node.h"

#include <string.h>

#include "esc_messages.h"

#define US_PER_S 1000000u
#define HEALTH_OK 0u
#define HEALTH_WARNING 1u
#define MODE_OPERATIONAL 0u

esc_node_config esc_node_default_config(uint8_t node_id, uint8_t esc_index)
{
    esc_node_config c;
    memset(&c, 0, sizeof c);
    c.node_id = node_id;
    c.esc_index = esc_index;
    c.status_priority = 16u;      /* UAVCAN v0 "medium" */
    c.node_status_priority = 24u; /* "low": NodeStatus is housekeeping */
    c.command_timeout_us = 500000u;
    c.ramp_rate_raw_per_s = 32764u; /* 400 %/s: full scale in 0.25 s */
    c.status_period_us = 100000u;
    c.node_status_period_us = 1000000u;
    c.transfer_timeout_us = 1000000u;
    return c;
}

static bool config_valid(const esc_node_config *c)
{
    return c->node_id >= 1u && c->node_id <= DC_NODE_ID_MAX && c->esc_index < ESC_RAW_COMMAND_MAX_CMDS &&
           c->status_priority <= DC_PRIORITY_MAX && c->node_status_priority <= DC_PRIORITY_MAX &&
           c->command_source_count <= ESC_NODE_MAX_SOURCES && c->command_timeout_us > 0u &&
           c->status_period_us > 0u && c->node_status_period_us > 0u;
}

int esc_node_init(esc_node *node, const esc_node_config *config, const esc_hardware *hardware,
                  void *user, uint64_t start_us)
{
    if (node == NULL || config == NULL || hardware == NULL || hardware->read_telemetry == NULL ||
        hardware->set_duty == NULL || !config_valid(config)) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    memset(node, 0, sizeof *node);
    node->config = *config;
    node->hardware = *hardware;
    node->user = user;
    dc_rx_init(&node->rx, config->transfer_timeout_us);
    node->start_us = start_us;
    node->next_status_us = start_us;
    node->next_node_status_us = start_us;
    return ESC_NODE_OK;
}

static bool source_allowed(const esc_node_config *c, uint8_t source)
{
    if (c->command_source_count == 0u) {
        return true;
    }
    for (size_t i = 0; i < c->command_source_count; i++) {
        if (c->command_source_node_ids[i] == source) {
            return true;
        }
    }
    return false;
}

static void apply_command(esc_node *node, uint64_t now_us, const dc_transfer *t)
{
    if (!source_allowed(&node->config, t->source_node_id)) {
        node->counters.unexpected_source++;
        return;
    }
    esc_raw_command cmd;
    if (esc_raw_command_decode(t->payload, t->len, &cmd) != ESC_MSG_OK) {
        node->counters.bad_payload++;
        return;
    }
    if (cmd.len <= node->config.esc_index) {
        node->counters.short_command++;
        return;
    }
    int32_t value = cmd.cmd[node->config.esc_index];
    if (value < -ESC_DUTY_MAX) {
        node->counters.out_of_range++; /* only -8192 fits in int14 beyond the scale */
        value = -ESC_DUTY_MAX;
    }
    node->last_command_us = now_us;
    if (!node->armed && value != 0) {
        node->armed = true;
        node->timed_out = false;
    }
    if (node->armed) {
        node->target_raw = value;
    }
}

int esc_node_on_frame(esc_node *node, uint64_t now_us, const dc_frame *frame)
{
    if (node == NULL || frame == NULL) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    /* Only RawCommand matters; everything else on the bus is someone else's traffic. */
    if (frame->len > DC_FRAME_DATA_MAX) {
        node->counters.bad_frame++;
        return ESC_NODE_OK;
    }
    if (dc_id_is_service(frame->id) || dc_id_data_type(frame->id) != ESC_RAW_COMMAND_ID ||
        dc_id_source(frame->id) == node->config.node_id) {
        return ESC_NODE_OK;
    }
    dc_transfer transfer;
    const int rc = dc_rx_accept(&node->rx, now_us, frame, ESC_RAW_COMMAND_SIGNATURE, &transfer);
    if (rc == DC_TRANSFER_DONE) {
        apply_command(node, now_us, &transfer);
    } else if (rc == DC_ERR_BAD_CRC) {
        node->counters.bad_crc++;
    } else if (rc < 0) {
        node->counters.bad_frame++;
    }
    return ESC_NODE_OK;
}

static void check_timeout(esc_node *node, uint64_t now_us)
{
    if (node->armed && now_us >= node->last_command_us &&
        now_us - node->last_command_us >= node->config.command_timeout_us) {
        node->armed = false;
        node->timed_out = true;
        node->target_raw = 0;
        node->duty_raw = 0;
        node->ramp_accumulator = 0;
        node->error_count++;
    }
}

static void ramp(esc_node *node, uint64_t now_us)
{
    const uint64_t dt_us = node->polled && now_us > node->last_poll_us ? now_us - node->last_poll_us : 0u;
    node->ramp_accumulator += (uint64_t)node->config.ramp_rate_raw_per_s * dt_us;
    const uint64_t step = node->ramp_accumulator / US_PER_S;
    node->ramp_accumulator %= US_PER_S;
    const int32_t gap = node->target_raw - node->duty_raw;
    const uint64_t distance = (uint64_t)(gap < 0 ? -gap : gap);
    const int32_t move = (int32_t)(step < distance ? step : distance);
    node->duty_raw += gap < 0 ? -move : move;
    if (node->duty_raw == node->target_raw) {
        node->ramp_accumulator = 0; /* no credit saved up while holding */
    }
}

static uint8_t power_rating_pct(int32_t duty_raw)
{
    const uint32_t magnitude = (uint32_t)(duty_raw < 0 ? -duty_raw : duty_raw);
    /* round(|d| * 100 / 8191): never a tie, since 8191 is prime and |d| < 8191 off the ends. */
    return (uint8_t)((magnitude * 200u + (uint32_t)ESC_DUTY_MAX) / (2u * (uint32_t)ESC_DUTY_MAX));
}

static int publish_status(esc_node *node, dc_frame *out, size_t capacity)
{
    esc_telemetry telemetry;
    node->hardware.read_telemetry(node->user, node->duty_raw, &telemetry);
    const esc_status msg = {
        .error_count = node->error_count,
        .voltage_v = telemetry.voltage_v,
        .current_a = telemetry.current_a,
        .temperature_k = telemetry.temperature_k,
        .rpm = telemetry.rpm,
        .power_rating_pct = power_rating_pct(node->duty_raw),
        .esc_index = node->config.esc_index,
    };
    uint8_t payload[ESC_STATUS_BYTES];
    const int len = esc_status_encode(&msg, payload, sizeof payload);
    const uint32_t id = dc_message_id(node->config.status_priority, ESC_STATUS_ID, node->config.node_id);
    const int n = dc_encode_transfer(id, node->status_transfer_id, ESC_STATUS_SIGNATURE, payload, (size_t)len,
                                     out, capacity);
    node->status_transfer_id = (uint8_t)((node->status_transfer_id + 1u) % DC_TRANSFER_ID_MODULO);
    return n;
}

static int publish_node_status(esc_node *node, uint64_t now_us, dc_frame *out, size_t capacity)
{
    const node_status msg = {
        .uptime_sec = (uint32_t)((now_us - node->start_us) / US_PER_S),
        .health = (node->error_count > 0u && node->timed_out) ? HEALTH_WARNING : HEALTH_OK,
        .mode = MODE_OPERATIONAL,
        .sub_mode = 0u,
        .vendor_specific_status_code = 0u,
    };
    uint8_t payload[NODE_STATUS_BYTES];
    const int len = node_status_encode(&msg, payload, sizeof payload);
    const uint32_t id = dc_message_id(node->config.node_status_priority, NODE_STATUS_ID, node->config.node_id);
    const int n = dc_encode_transfer(id, node->node_status_transfer_id, NODE_STATUS_SIGNATURE, payload,
                                     (size_t)len, out, capacity);
    node->node_status_transfer_id = (uint8_t)((node->node_status_transfer_id + 1u) % DC_TRANSFER_ID_MODULO);
    return n;
}

int esc_node_poll(esc_node *node, uint64_t now_us, dc_frame *out, size_t capacity)
{
    if (node == NULL || out == NULL) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    if (capacity < ESC_NODE_MAX_FRAMES_PER_POLL) {
        return ESC_NODE_ERR_CAPACITY;
    }
    const int32_t duty_before = node->duty_raw;
    check_timeout(node, now_us);
    ramp(node, now_us);
    node->last_poll_us = now_us;
    node->polled = true;
    if (node->duty_raw != duty_before) {
        node->hardware.set_duty(node->user, node->duty_raw);
    }

    int count = 0;
    if (now_us >= node->next_status_us) {
        count += publish_status(node, &out[count], capacity - (size_t)count);
        node->next_status_us += node->config.status_period_us;
    }
    if (now_us >= node->next_node_status_us) {
        count += publish_node_status(node, now_us, &out[count], capacity - (size_t)count);
        node->next_node_status_us += node->config.node_status_period_us;
    }
    return count;
}
