/* The shared library's surface for the host (Python ctypes): what a foreign caller needs
 * beyond the module headers — sizes of the opaque structs it must allocate, accessors so
 * it never mirrors esc_node's layout, and whole-transfer codec helpers for the vector
 * tests and the codec benchmark. Not part of the firmware proper. */
#ifndef ESCFW_API_H
#define ESCFW_API_H

#include <stddef.h>
#include <stdint.h>

#include "dronecan_frame.h"
#include "esc_messages.h"
#include "esc_node.h"

/* Bumped when a struct shared with the host (config, counters, frame, telemetry) changes. */
#define ESCFW_ABI_VERSION 1u

uint32_t escfw_abi_version(void);
size_t escfw_sizeof_node(void);
size_t escfw_sizeof_rx(void);

int32_t escfw_node_duty_raw(const esc_node *node);
uint32_t escfw_node_error_count(const esc_node *node);
int escfw_node_armed(const esc_node *node);
void escfw_node_counters(const esc_node *node, esc_node_counters *out);

/* RawCommand cmd[0..n) -> frames, as a command source would send it.
 * Returns the frame count or a negative DC_ERR_* / ESC_MSG_ERR_*. O(n). */
int escfw_raw_command_to_frames(const int16_t *cmd, size_t n, uint8_t priority, uint8_t source_node_id,
                                uint8_t transfer_id, dc_frame *out, size_t capacity);

/* Look up the signature of a data type the firmware knows (1030, 1034, 341).
 * Returns 1 and *signature, or 0 for an unknown type. */
int escfw_signature(uint16_t data_type_id, uint64_t *signature);

/* Feed one frame of a known data type to `rx` (escfw_sizeof_rx bytes, dc_rx_init'ed).
 * On DC_TRANSFER_DONE copies the payload (<= DC_RX_PAYLOAD_MAX bytes) to payload_out and
 * its length to *len_out. Frames of unknown data types give DC_ERR_ARGUMENT. */
int escfw_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, uint8_t *payload_out, size_t *len_out);

/* Codec benchmark loops, timed by the caller: `iterations` RawCommands of `n` commands
 * encoded to frames (resp. decoded from frames through a receiver). Return a checksum so
 * the work cannot be optimised away. */
uint32_t escfw_bench_encode(size_t iterations, size_t n);
uint32_t escfw_bench_decode(size_t iterations, size_t n);

#endif
