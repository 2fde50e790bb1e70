/* DroneCAN (UAVCAN v0) transport layer: CAN identifiers, tail bytes, transfer CRC,
 * splitting a transfer into frames and reassembling frames into transfers.
 *
 * Only message (broadcast) transfers are handled: the ESC node neither serves nor
 * calls services. No allocation, no globals: the receiver's state lives in a
 * caller-owned `dc_rx`, time is passed in as microseconds of a monotonic clock. */
#ifndef DRONECAN_FRAME_H
#define DRONECAN_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define DC_FRAME_DATA_MAX 8u   /* classic CAN */
#define DC_FRAME_CHUNK_MAX 7u  /* payload bytes per frame: one byte is the tail byte */
#define DC_PRIORITY_MAX 31u
#define DC_NODE_ID_MAX 127u
#define DC_TRANSFER_ID_MODULO 32u

/* Return codes shared by the transport functions (negative = the frame was dropped). */
enum {
    DC_OK = 0,                /* frame accepted, transfer not complete yet */
    DC_TRANSFER_DONE = 1,     /* a whole transfer is in *out */
    DC_ERR_ARGUMENT = -1,     /* caller's mistake (NULL, out-of-range field) */
    DC_ERR_CAPACITY = -2,     /* output array too small; nothing written */
    DC_ERR_EMPTY_FRAME = -3,  /* no tail byte */
    DC_ERR_NOT_MESSAGE = -4,  /* service frame: not for this receiver */
    DC_ERR_MISSED_START = -5, /* continuation of a transfer whose start was not seen */
    DC_ERR_WRONG_TOGGLE = -6, /* toggle bit out of sequence: transfer abandoned */
    DC_ERR_SHORT_FRAME = -7,  /* first frame of a multi-frame transfer too short for the CRC */
    DC_ERR_TOO_LONG = -8,     /* transfer longer than DC_RX_PAYLOAD_MAX: abandoned */
    DC_ERR_BAD_CRC = -9,      /* transfer CRC mismatch: transfer dropped */
    DC_ERR_NO_SESSION = -10   /* every reassembly slot busy with a live transfer */
};

typedef struct {
    uint32_t id;  /* 29-bit extended identifier */
    uint8_t len;  /* 0..8 */
    uint8_t data[DC_FRAME_DATA_MAX];
} dc_frame;

/* Message frame identifier: priority (5 bits) | data type ID (16) | 0 (message) | source (7).
 * Arguments above their field width are masked to it. Pure, constant cost. */
uint32_t dc_message_id(uint8_t priority, uint16_t data_type_id, uint8_t source_node_id);

uint8_t dc_id_priority(uint32_t id);
uint16_t dc_id_data_type(uint32_t id); /* meaningful for message frames only */
uint8_t dc_id_source(uint32_t id);
bool dc_id_is_service(uint32_t id);

/* Tail byte: start (bit 7), end (6), toggle (5), transfer ID (4..0). */
uint8_t dc_tail_byte(bool start, bool end, bool toggle, uint8_t transfer_id);

/* CRC-16-CCITT (poly 0x1021, no reflection) continued from `crc` over `len` bytes. */
uint16_t dc_crc16_add(uint16_t crc, const uint8_t *bytes, size_t len);

/* Transfer CRC of a multi-frame transfer: CRC-16-CCITT from 0xFFFF over the data type
 * signature (8 bytes, little-endian) then the payload. Cost: O(len). */
uint16_t dc_transfer_crc(uint64_t signature, const uint8_t *payload, size_t len);

/* Number of frames a payload of `len` bytes takes (1 if len <= 7, else ceil((len+2)/7)). */
size_t dc_frame_count(size_t len);

/* Split one message transfer into frames: `out[0..n)` with n = dc_frame_count(len), each
 * with the identifier `can_id`; multi-frame transfers carry the transfer CRC first.
 * Returns n, DC_ERR_CAPACITY if capacity < n, DC_ERR_ARGUMENT on NULL pointers (payload
 * may be NULL when len is 0). The caller owns all buffers. Cost: O(len). */
int dc_encode_transfer(uint32_t can_id, uint8_t transfer_id, uint64_t signature,
                       const uint8_t *payload, size_t len, dc_frame *out, size_t capacity);

/* ---- Reassembly ---- */

/* RawCommand with 20 commands is 35 bytes, the largest transfer the node accepts. */
#define DC_RX_PAYLOAD_MAX 35u
/* Concurrent multi-frame transfers tracked; a slot frees when its transfer completes,
 * fails or times out. */
#define DC_RX_SESSIONS 8u

typedef struct {
    uint64_t last_frame_us;
    uint16_t crc;         /* expected, from the first frame */
    uint16_t data_type_id;
    uint8_t source_node_id;
    uint8_t transfer_id;
    uint8_t next_toggle;
    uint8_t len;
    bool active;
    uint8_t payload[DC_RX_PAYLOAD_MAX];
} dc_rx_session;

typedef struct {
    uint64_t transfer_timeout_us;
    dc_rx_session sessions[DC_RX_SESSIONS];
    uint8_t single_payload[DC_FRAME_CHUNK_MAX]; /* single-frame transfers land here */
} dc_rx;

typedef struct {
    uint64_t timestamp_us;   /* time of the frame that completed it */
    const uint8_t *payload;  /* borrowed from the dc_rx: valid until its next dc_rx_accept */
    size_t len;
    uint16_t data_type_id;
    uint8_t source_node_id;
    uint8_t transfer_id;
    uint8_t priority;
} dc_transfer;

/* Prepare an empty receiver. A multi-frame transfer whose next frame does not arrive
 * within `transfer_timeout_us` is abandoned. */
void dc_rx_init(dc_rx *rx, uint64_t transfer_timeout_us);

/* Feed one frame. The caller has decided it wants this data type and passes its
 * signature (needed for the CRC). Transfers are told apart by (source node, data type,
 * transfer ID): a start frame opens (or restarts) its transfer; continuation frames
 * must follow with alternating toggle bits starting at 0.
 * Returns DC_TRANSFER_DONE with *out filled, DC_OK while a transfer is incomplete, or
 * a negative DC_ERR_* (the frame is dropped; a transfer it belonged to is abandoned).
 * Cost: O(DC_RX_SESSIONS + frame length), plus O(transfer length) for the CRC on the
 * last frame. */
int dc_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, uint64_t signature,
                 dc_transfer *out);

#endif
