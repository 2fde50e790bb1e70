#include "esc_node.h"

#include <string.h>

#include "esc_messages.h"

#define US_PER_S 1000000u
#define HEALTH_OK 0u
#define HEALTH_WARNING 1u
#define MODE_OPERATIONAL 0u

const char *const esc_node_counter_names[] = {
    "commands", "unexpected_source", "short_command", "out_of_range", "timeouts",
};

esc_node_config esc_node_default_config(uint8_t node_id, uint8_t esc_index)
{
    esc_node_config c;
    memset(&c, 0, sizeof c);
    c.node_id = node_id;
    c.esc_index = esc_index;
    c.command_timeout_us = 500000u;
    c.ramp_rate_raw_per_s = 32764u; /* 400 %/s: full scale in 0.25 s */
    c.status_period_us = 100000u;
    c.node_status_period_us = 1000000u;
    return c;
}

void esc_node_allow_source(esc_node_config *config, uint8_t node_id)
{
    config->command_sources[(node_id & DC_NODE_ID_MAX) / 8u] |= (uint8_t)(1u << (node_id % 8u));
}

static bool config_valid(const esc_node_config *c)
{
    return c->node_id >= 1u && c->node_id <= DC_NODE_ID_MAX && c->esc_index < ESC_RAW_COMMAND_MAX_CMDS &&
           c->command_timeout_us > 0u && c->status_period_us > 0u && c->node_status_period_us > 0u;
}

int esc_node_init(esc_node *node, const esc_node_config *config, const esc_hardware *hardware,
                  void *user, uint64_t start_us)
{
    static const dc_data_type *const subscriptions[] = {&esc_raw_command_type};
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    if (node == NULL || config == NULL || hardware == NULL || hardware->read_telemetry == NULL ||
        hardware->set_duty == NULL || !config_valid(config)) {
        return ESC_NODE_ERR_ARGUMENT;
    }
    memset(node, 0, sizeof *node);
    node->config = *config;
    node->hardware = *hardware;
    node->user = user;
    (void)dc_rx_init(&node->rx, config->node_id, subscriptions, 1u, known, sizeof known / sizeof known[0],
                     node->rx_sessions, sizeof node->rx_sessions / sizeof node->rx_sessions[0]);
    node->start_us = start_us;
    node->next_status_us = start_us;
    node->next_node_status_us = start_us;
    return ESC_NODE_OK;
}

static bool source_allowed(const esc_node_config *c, uint8_t source)
{
    bool any_listed = false;
    for (size_t i = 0; i < sizeof c->command_sources; i++) {
        any_listed = any_listed || c->command_sources[i] != 0u;
    }
    return !any_listed || (c->command_sources[source / 8u] & (1u << (source % 8u))) != 0u;
}

static void apply_command(esc_node *node, uint64_t now_us, const dc_transfer *t)
{
    if (!source_allowed(&node->config, t->source_node_id)) {
        node->counters.unexpected_source++;
        return;
    }
    esc_raw_command cmd;
    (void)esc_raw_command_decode(t->payload, t->len, &cmd); /* the receiver checked the length */
    if (cmd.len <= node->config.esc_index) {
        node->counters.short_command++;
        return;
    }
    int32_t value = cmd.cmd[node->config.esc_index];
    if (value < -ESC_DUTY_MAX) {
        node->counters.out_of_range++; /* -8192, the one int14 value beyond the scale */
        value = -ESC_DUTY_MAX;
    }
    node->counters.commands++;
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
    dc_transfer transfer;
    if (dc_rx_accept(&node->rx, now_us, frame, &transfer) == DC_TRANSFER_DONE) {
        apply_command(node, now_us, &transfer);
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
        node->duty_raw = 0; /* at once: a lost link must not leave the motor running */
        node->ramp_accumulator = 0;
        node->counters.timeouts++;
    }
}

static void ramp(esc_node *node, uint64_t now_us)
{
    const uint64_t dt_us = node->polled && now_us > node->last_poll_us ? now_us - node->last_poll_us : 0u;
    const uint64_t rate = node->config.ramp_rate_raw_per_s;
    const int32_t gap = node->target_raw - node->duty_raw;
    const uint64_t distance = (uint64_t)(gap < 0 ? -gap : gap);
    uint64_t step;
    if (rate != 0u && dt_us > (UINT64_MAX - node->ramp_accumulator) / rate) {
        step = UINT64_MAX; /* the exact sum would not fit in 64 bits; it covers any distance */
        node->ramp_accumulator = 0u;
    } else {
        node->ramp_accumulator += rate * dt_us;
        step = node->ramp_accumulator / US_PER_S;
        node->ramp_accumulator %= US_PER_S; /* keep the fraction: the average rate is exact */
    }
    const int32_t move = (int32_t)(step < distance ? step : distance);
    node->duty_raw += gap < 0 ? -move : move;
    if (node->duty_raw == node->target_raw) {
        node->ramp_accumulator = 0; /* no credit saved up while holding */
    }
}

static uint8_t power_rating_pct(int32_t duty_raw)
{
    const uint32_t magnitude = (uint32_t)(duty_raw < 0 ? -duty_raw : duty_raw);
    /* round(|d| * 100 / 8191) in integers: 8191 is prime, so no ties exist. */
    return (uint8_t)((magnitude * 100u + 4095u) / (uint32_t)ESC_DUTY_MAX);
}

static int publish_status(esc_node *node, dc_frame *out, size_t capacity)
{
    esc_telemetry telemetry;
    node->hardware.read_telemetry(node->user, node->duty_raw, &telemetry);
    const esc_status msg = {
        node->counters.timeouts, telemetry.voltage_v, telemetry.current_a, telemetry.temperature_k,
        telemetry.rpm,           power_rating_pct(node->duty_raw),          node->config.esc_index,
    };
    uint8_t payload[ESC_STATUS_BYTES];
    const int len = esc_status_encode(&msg, payload, sizeof payload);
    const int n = dc_encode_transfer(dc_message_id(ESC_NODE_PRIORITY, ESC_STATUS_ID, node->config.node_id),
                                     node->status_transfer_id, ESC_STATUS_SIGNATURE, payload, (size_t)len, out,
                                     capacity);
    node->status_transfer_id = (uint8_t)((node->status_transfer_id + 1u) % DC_TRANSFER_ID_MODULO);
    return n;
}

static int publish_node_status(esc_node *node, uint64_t now_us, dc_frame *out, size_t capacity)
{
    const node_status msg = {
        (uint32_t)((now_us - node->start_us) / US_PER_S), /* now >= next >= start here */
        node->timed_out ? HEALTH_WARNING : HEALTH_OK,
        MODE_OPERATIONAL,
        0u,
        0u,
    };
    uint8_t payload[NODE_STATUS_BYTES];
    const int len = node_status_encode(&msg, payload, sizeof payload);
    const int n = dc_encode_transfer(dc_message_id(ESC_NODE_PRIORITY, NODE_STATUS_ID, node->config.node_id),
                                     node->node_status_transfer_id, NODE_STATUS_SIGNATURE, payload,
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
    dc_rx_expire(&node->rx, now_us);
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
