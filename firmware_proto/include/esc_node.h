/* The ESC node as its MCU runs it: RawCommand in, duty out through a ramp, a command
 * timeout that disarms, esc.Status and NodeStatus published periodically.
 * The behaviour is docs/esc_node.md, kept bit for bit with the Python node.
 *
 * In the manner of libcanard: the node is one caller-owned struct (no globals, no
 * allocation), time is passed in (microseconds of a monotonic clock), the hardware sits
 * behind a callback table with a `void *user` pointer, and nothing blocks. */
#ifndef ESC_NODE_H
#define ESC_NODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "dronecan_frame.h"

#define ESC_DUTY_MAX 8191               /* duty_raw in -8191..8191 <-> -100..100 % */
#define ESC_NODE_PRIORITY 16u           /* every frame the node sends */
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

/* The hardware. Callbacks are made from esc_node_poll only, never re-entrantly, with the
 * `user` pointer given to esc_node_init. */
typedef struct {
    /* Measure the motor running at `duty_raw`; must fill all of *out. */
    void (*read_telemetry)(void *user, int32_t duty_raw, esc_telemetry *out);
    /* Drive the motor at `duty_raw` (-8191..8191); called whenever the duty changes. */
    void (*set_duty)(void *user, int32_t duty_raw);
} esc_hardware;

typedef struct {
    uint8_t node_id;   /* 1..127 */
    uint8_t esc_index; /* which cmd[] element is ours, 0..19 */
    /* Allow-list of command sources as a bitmap, bit (id % 8) of byte (id / 8); all zero:
     * accept RawCommand from any other node. A bitmap has no length limit to disagree on. */
    uint8_t command_sources[16];
    uint64_t command_timeout_us;    /* > 0 */
    uint64_t ramp_rate_raw_per_s;
    uint64_t status_period_us;      /* > 0 */
    uint64_t node_status_period_us; /* > 0 */
} esc_node_config;

/* Add `node_id` (1..127) to config's allow-list. */
void esc_node_allow_source(esc_node_config *config, uint8_t node_id);

/* What the node itself counts, on top of its receiver's dc_rx_counters. */
typedef struct {
    uint32_t commands;          /* RawCommands taken (they refresh the timeout) */
    uint32_t unexpected_source; /* RawCommand from a node not in the allow-list */
    uint32_t short_command;     /* RawCommand without an element for our index */
    uint32_t out_of_range;      /* -8192 received and clamped to -8191 */
    uint32_t timeouts;          /* disarmed by the command timeout (= Status error_count) */
} esc_node_counters;

#define ESC_NODE_COUNTER_COUNT (sizeof(esc_node_counters) / sizeof(uint32_t))
extern const char *const esc_node_counter_names[]; /* in struct order */

typedef struct {
    esc_node_config config;
    esc_hardware hardware;
    void *user;
    dc_rx rx;
    dc_rx_session rx_sessions[DC_RX_SESSIONS_FOR(1u)]; /* RawCommand from each source: 7 KiB */
    esc_node_counters counters;
    uint64_t start_us;
    uint64_t last_command_us;
    uint64_t last_poll_us;
    uint64_t ramp_accumulator;
    uint64_t next_status_us;
    uint64_t next_node_status_us;
    int32_t duty_raw;
    int32_t target_raw;
    bool armed;
    bool timed_out; /* from a timeout until armed again: NodeStatus health WARNING */
    bool polled;
    uint8_t status_transfer_id;
    uint8_t node_status_transfer_id;
} esc_node;

/* docs/esc_node.md's defaults for `node_id` and `esc_index`. Pure. */
esc_node_config esc_node_default_config(uint8_t node_id, uint8_t esc_index);

/* Validate and copy `config`, start the node disarmed at duty 0 at `start_us` (first
 * Status and NodeStatus due then). Does not call the hardware. Returns ESC_NODE_OK or
 * ESC_NODE_ERR_ARGUMENT (node untouched). The node must stay where it is afterwards
 * (its receiver points into it). Times up to 2^62 us never overflow.
 * Cost: O(sizeof(esc_node)). */
int esc_node_init(esc_node *node, const esc_node_config *config, const esc_hardware *hardware,
                  void *user, uint64_t start_us);

/* Receive one CAN frame. A completed RawCommand updates target and arming at once; all
 * else is ignored or counted and dropped. Never calls the hardware.
 * Returns ESC_NODE_OK, or ESC_NODE_ERR_ARGUMENT (NULL).
 * Cost: that of dc_rx_accept. */
int esc_node_on_frame(esc_node *node, uint64_t now_us, const dc_frame *frame);

/* Advance to `now_us`: expire stale reassemblies, the command timeout, the ramp
 * (set_duty if the duty moved), then what is due: Status (read_telemetry once) before
 * NodeStatus, at most one of each. Writes the frames to out[0..n) and returns n; or
 * ESC_NODE_ERR_CAPACITY (capacity < ESC_NODE_MAX_FRAMES_PER_POLL) / ESC_NODE_ERR_ARGUMENT,
 * node unchanged. Cost: O(1), O(127) while a reassembly is in progress, plus one 14-byte
 * and one 7-byte encoding when they are due. */
int esc_node_poll(esc_node *node, uint64_t now_us, dc_frame *out, size_t capacity);

#endif
