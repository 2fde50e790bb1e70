/* The ESC node as its MCU runs it: RawCommand in, duty out through a ramp, a command
 * timeout that disarms, esc.Status and NodeStatus published periodically.
 * The behaviour is docs/esc_node.md, kept bit for bit with the Python node.
 *
 * In the manner of libcanard: the node is one caller-owned struct (no globals, no
 * allocation), time is passed in (microseconds of a monotonic clock), the hardware sits
 * behind a callback table with a `void *user` pointer, and the node never blocks. */
#ifndef ESC_NODE_H
#define ESC_NODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "dronecan_frame.h"

#define ESC_DUTY_MAX 8191              /* duty_raw in -8191..8191 <-> -100..100 % */
#define ESC_NODE_MAX_SOURCES 16u       /* size of the command source allow-list */
#define ESC_NODE_MAX_FRAMES_PER_POLL 4u /* Status (3 frames) + NodeStatus (1) */

enum {
    ESC_NODE_OK = 0,
    ESC_NODE_ERR_ARGUMENT = -1, /* NULL pointer, invalid configuration */
    ESC_NODE_ERR_CAPACITY = -2  /* poll's output array below ESC_NODE_MAX_FRAMES_PER_POLL */
};

typedef struct {
    float voltage_v;
    float current_a;
    float temperature_k;
    int32_t rpm;
} esc_telemetry;

/* The hardware. Both callbacks are called from within esc_node_poll only, never
 * re-entrantly; `user` is the pointer given to esc_node_init. */
typedef struct {
    /* Measure the motor while it runs at `duty_raw`; must fill all of *out. */
    void (*read_telemetry)(void *user, int32_t duty_raw, esc_telemetry *out);
    /* Drive the motor at `duty_raw` (-8191..8191); called whenever the duty changes. */
    void (*set_duty)(void *user, int32_t duty_raw);
} esc_hardware;

typedef struct {
    uint8_t node_id;   /* 1..127 */
    uint8_t esc_index; /* which cmd[] element is ours, 0..19 */
    uint8_t status_priority;      /* 0..31 */
    uint8_t node_status_priority; /* 0..31 */
    uint8_t command_source_count; /* 0 = accept any source */
    uint8_t command_source_node_ids[ESC_NODE_MAX_SOURCES];
    uint32_t command_timeout_us;    /* > 0 */
    uint32_t ramp_rate_raw_per_s;
    uint32_t status_period_us;      /* > 0 */
    uint32_t node_status_period_us; /* > 0 */
    uint32_t transfer_timeout_us;   /* multi-frame reassembly */
} esc_node_config;

/* Peer garbage and misdirected commands, counted and dropped. */
typedef struct {
    uint32_t unexpected_source; /* RawCommand from a node not in the allow-list */
    uint32_t short_command;     /* RawCommand without an element for our index */
    uint32_t out_of_range;      /* -8192 received and clamped */
    uint32_t bad_frame;         /* frame dropped by reassembly (toggle, missed start, ...) */
    uint32_t bad_crc;           /* multi-frame RawCommand with a wrong transfer CRC */
    uint32_t bad_payload;       /* RawCommand of an impossible length */
} esc_node_counters;

typedef struct {
    esc_node_config config;
    esc_hardware hardware;
    void *user;
    dc_rx rx;
    esc_node_counters counters;
    uint64_t start_us;
    uint64_t last_command_us;
    uint64_t last_poll_us;
    uint64_t ramp_accumulator;
    uint64_t next_status_us;
    uint64_t next_node_status_us;
    uint32_t error_count; /* timeouts, published in esc.Status */
    int32_t duty_raw;
    int32_t target_raw;
    bool armed;
    bool timed_out; /* disarmed by a timeout and not re-armed since: NodeStatus WARNING */
    bool polled;
    uint8_t status_transfer_id;
    uint8_t node_status_transfer_id;
} esc_node;

/* Default values of docs/esc_node.md for `node_id` and `esc_index`. */
esc_node_config esc_node_default_config(uint8_t node_id, uint8_t esc_index);

/* Validate `config`, copy it and start the node disarmed at duty 0 at time `start_us`
 * (first Status and NodeStatus due then). Does not call the hardware.
 * Returns ESC_NODE_OK or ESC_NODE_ERR_ARGUMENT (node untouched). Cost: O(sizeof node). */
int esc_node_init(esc_node *node, const esc_node_config *config, const esc_hardware *hardware,
                  void *user, uint64_t start_us);

/* Receive one CAN frame (29-bit ID). RawCommands update the target and arming state;
 * frames of other data types, services and the node's own frames are ignored; garbage
 * is counted in node->counters. Never calls the hardware.
 * Returns ESC_NODE_OK or ESC_NODE_ERR_ARGUMENT (NULL). Cost: O(DC_RX_SESSIONS + frame),
 * O(35) more when it completes a RawCommand. */
int esc_node_on_frame(esc_node *node, uint64_t now_us, const dc_frame *frame);

/* Advance to `now_us`: command timeout, then ramp (set_duty if the duty moved), then the
 * publications that are due (Status before NodeStatus, read_telemetry once per Status).
 * Writes up to ESC_NODE_MAX_FRAMES_PER_POLL frames to out[]; returns their number, or
 * ESC_NODE_ERR_CAPACITY / ESC_NODE_ERR_ARGUMENT with the node unchanged.
 * Cost: O(1) plus one encoded Status (14 bytes) and NodeStatus (7 bytes). */
int esc_node_poll(esc_node *node, uint64_t now_us, dc_frame *out, size_t capacity);

#endif
