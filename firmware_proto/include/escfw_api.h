/* The shared library's surface for the host (Python ctypes): what a foreign caller needs
 * beyond the module headers — sizes of the structs it allocates, accessors so it never
 * mirrors esc_node's or dc_rx's layout, and whole-transfer codec helpers for the vector
 * tests and the codec benchmark. Not part of the firmware proper. */
#ifndef ESCFW_API_H
#define ESCFW_API_H

#include <stddef.h>
#include <stdint.h>

#include "dronecan_frame.h"
#include "esc_messages.h"
#include "esc_node.h"

/* Bumped whenever a struct the host mirrors (dc_frame, esc_node_config, esc_telemetry,
 * escfw_transfer) or a signature here changes; the binding refuses a mismatch. */
#define ESCFW_ABI_VERSION 6u

uint32_t escfw_abi_version(void);
/* sizeof dc_frame, esc_node_config, esc_telemetry, escfw_transfer, esc_hardware: the host
 * checks its mirrors against these at load time. */
void escfw_layout(size_t out[5]);
size_t escfw_sizeof_node(void);
size_t escfw_sizeof_receiver(void);

/* A receiver with storage for every known type's sessions, as one block for the host. */
typedef struct {
    dc_rx rx;
    dc_rx_session sessions[DC_RX_SESSIONS_FOR(DC_RX_MAX_SUBSCRIPTIONS)];
} escfw_receiver;

/* Counters as one flat array: the receiver's (dc_rx_counter_names), then the node's
 * (esc_node_counter_names). */
size_t escfw_counter_count(void);
size_t escfw_rx_counter_count(void); /* the first DC_RX_COUNTER_COUNT of them */
const char *escfw_counter_name(size_t index); /* NULL beyond the count */
void escfw_node_counters(const esc_node *node, uint32_t *out);     /* escfw_counter_count() values */
void escfw_rx_counters(const escfw_receiver *r, uint32_t *out); /* DC_RX_COUNTER_COUNT values */

int32_t escfw_node_duty_raw(const esc_node *node);
int escfw_node_armed(const esc_node *node);

/* esc_node_on_frame / dc_rx_accept taking the frame as (id, bytes, length), so a host
 * passes its buffer without filling a dc_frame: `len` may exceed 8 (CAN FD), then only
 * the length is looked at (bad_length). */
int escfw_node_on_frame(esc_node *node, uint64_t now_us, uint32_t id, const uint8_t *data, size_t len);

/* Many nodes in one call, for a host whose every call costs far more than the work (ctypes:
 * ~1 us a call against ~0.1 us a frame). They do exactly what the single calls do, in
 * the same order; nodes[] must point to distinct initialised nodes.
 *
 * escfw_nodes_on_frames: each of frames[0..n_frames) in turn goes to each of
 * nodes[0..n_nodes) in turn (esc_node_on_frame). A frame's `len` may exceed 8 (CAN FD):
 * then, as for escfw_node_on_frame, only the length is looked at (bad_length).
 * Returns ESC_NODE_OK, or ESC_NODE_ERR_ARGUMENT (a NULL array or node, n_nodes above
 * ESCFW_BATCH_MAX_NODES) with no node touched. Cost: n_frames x n_nodes dc_rx_accept.
 *
 * escfw_nodes_poll: esc_node_poll of nodes[0..n_nodes) in turn at now_us, their frames
 * one after another in out[0..); counts[i] is node i's frame count and duties[i] its duty
 * after the poll (what escfw_node_duty_raw would read). Returns the total, or
 * ESC_NODE_ERR_CAPACITY (capacity < n_nodes x ESC_NODE_MAX_FRAMES_PER_POLL) /
 * ESC_NODE_ERR_ARGUMENT with no node polled. Callbacks as esc_node_poll makes them, node
 * by node. Cost: n_nodes esc_node_poll. */
#define ESCFW_BATCH_MAX_NODES 32u
int escfw_nodes_on_frames(esc_node *const *nodes, size_t n_nodes, uint64_t now_us, const dc_frame *frames,
                          size_t n_frames);
int escfw_nodes_poll(esc_node *const *nodes, size_t n_nodes, uint64_t now_us, dc_frame *out, size_t capacity,
                     uint8_t *counts, int32_t *duties);

/* A set_duty for hosts that read the duty back with escfw_node_duty_raw instead. */
void escfw_ignore_duty(void *user, int32_t duty_raw);

/* A receiver subscribed to the given known type IDs (1030, 1034, 341); all three are
 * known. Returns DC_OK or DC_ERR_ARGUMENT (unknown ID, too many). */
int escfw_rx_init(escfw_receiver *r, uint8_t own_node_id, const uint16_t *subscribed_ids, size_t count);
void escfw_rx_expire(escfw_receiver *r, uint64_t now_us);

typedef struct {
    uint64_t start_us;
    uint16_t data_type_id;
    uint8_t source_node_id;
    uint8_t transfer_id;
    uint8_t priority;
    uint8_t len;
    uint8_t payload[DC_RX_PAYLOAD_MAX];
} escfw_transfer;

/* dc_rx_accept with the frame as (id, bytes, length) and the transfer copied out (the
 * host cannot hold a borrowed pointer). */
int escfw_rx_accept(escfw_receiver *r, uint64_t now_us, uint32_t id, const uint8_t *data, size_t len,
                    escfw_transfer *out);

/* RawCommand cmd[0..n) -> frames, as a command source sends it. Returns the frame count
 * or DC_ERR_ARGUMENT (n > 20, NULL) / DC_ERR_CAPACITY. O(n). */
int escfw_raw_command_to_frames(const int16_t *cmd, size_t n, uint8_t priority, uint8_t source_node_id,
                                uint8_t transfer_id, dc_frame *out, size_t capacity);

/* Codec benchmark loops, timed by the caller: `iterations` RawCommands of `n` (<= 20)
 * commands encoded to frames, resp. decoded from their frames through a receiver.
 * They return a checksum so the work cannot be optimised away. */
uint32_t escfw_bench_encode(size_t iterations, size_t n);
uint32_t escfw_bench_decode(size_t iterations, size_t n);

#endif
