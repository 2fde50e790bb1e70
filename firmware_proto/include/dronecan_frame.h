/* DroneCAN (UAVCAN v0) transport layer on classic CAN: identifiers, tail bytes, the
 * transfer CRC, splitting a transfer into frames and reassembling frames into transfers.
 *
 * Only message (broadcast) transfers are reassembled: the ESC node neither serves nor
 * calls services. No allocation, no globals: a receiver's state is a caller-owned
 * `dc_rx`, time is passed in (microseconds of a monotonic clock).
 *
 * The reassembly rules and counter names are shared with the Python codec
 * (tests/vectors/README.md) and checked by the same vectors. */
#ifndef DRONECAN_FRAME_H
#define DRONECAN_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Frame identifiers follow the SocketCAN (and libcanard) convention: the 29-bit ID plus
 * flags in the top bits, so a driver's identifier can be handed over unchanged. */
#define DC_CAN_FRAME_EFF 0x80000000ul /* extended (29-bit) frame */
#define DC_CAN_FRAME_RTR 0x40000000ul /* remote request */
#define DC_CAN_FRAME_ERR 0x20000000ul /* error frame */
#define DC_CAN_EXT_ID_MASK 0x1FFFFFFFul

#define DC_FRAME_DATA_MAX 8u  /* classic CAN */
#define DC_FRAME_CHUNK_MAX 7u /* payload bytes per frame: the last byte is the tail byte */
#define DC_PRIORITY_MAX 31u
#define DC_NODE_ID_MAX 127u
#define DC_TRANSFER_ID_MODULO 32u
#define DC_TRANSFER_TIMEOUT_US 2000000u /* libcanard's transfer timeout */

enum {
    DC_TRANSFER_DONE = 1, /* a whole transfer is in *out */
    DC_OK = 0,            /* frame taken (transfer in progress) or ignored by design */
    DC_ERR_ARGUMENT = -1, /* caller's mistake (NULL, too many subscriptions) */
    DC_ERR_CAPACITY = -2, /* output array too small; nothing written */
    DC_ERR_DROPPED = -3   /* wire garbage: the frame was dropped and counted */
};

typedef struct {
    uint32_t id; /* 29-bit identifier | DC_CAN_FRAME_* flags */
    uint8_t len; /* data length, 0..8; a driver reporting more (CAN FD) gets `bad_length` */
    uint8_t data[DC_FRAME_DATA_MAX];
} dc_frame;

/* What the transport needs to know of a message type. */
typedef struct {
    uint16_t data_type_id;
    uint16_t max_payload_bytes; /* <= DC_RX_PAYLOAD_MAX */
    uint64_t signature;         /* DSDL data type signature: seeds the transfer CRC */
    bool (*length_ok)(size_t len); /* can a payload of this many bytes be decoded? */
} dc_data_type;

/* Extended identifier (with DC_CAN_FRAME_EFF) of a message frame:
 * priority (5 bits) | data type ID (16) | 0 = message (1) | source node ID (7).
 * Arguments beyond their field width are masked. Pure, constant cost. */
uint32_t dc_message_id(uint8_t priority, uint16_t data_type_id, uint8_t source_node_id);

/* CRC-16-CCITT (poly 0x1021, no reflection, no final xor) continued from `crc`. O(len). */
uint16_t dc_crc16_add(uint16_t crc, const uint8_t *bytes, size_t len);

/* The transfer CRC of a multi-frame transfer: CRC-16-CCITT from 0xFFFF over the data
 * type signature (8 bytes, little-endian), then the payload. O(len). */
uint16_t dc_transfer_crc(uint64_t signature, const uint8_t *payload, size_t len);

/* Frames a payload of `len` bytes takes: 1 up to 7 bytes, else ceil((len + 2) / 7). */
size_t dc_frame_count(size_t len);

/* Split one message transfer into out[0..n), n = dc_frame_count(len), all with `can_id`.
 * Multi-frame transfers carry the transfer CRC (little-endian) before the payload; tail
 * bytes: start 0x80, end 0x40, toggle 0x20 from 0, transfer ID & 0x1F.
 * Returns n, DC_ERR_CAPACITY (capacity < n) or DC_ERR_ARGUMENT (NULL; payload may be
 * NULL when len is 0). The caller owns all buffers. O(len). */
int dc_encode_transfer(uint32_t can_id, uint8_t transfer_id, uint64_t signature,
                       const uint8_t *payload, size_t len, dc_frame *out, size_t capacity);

/* ---- Reassembly ---- */

#define DC_RX_MAX_SUBSCRIPTIONS 3u
#define DC_RX_MAX_KNOWN 8u
#define DC_RX_PAYLOAD_MAX 35u /* RawCommand with 20 commands, the largest type here */

/* One counter per fate of a frame or transfer; names and order as the Python codec's
 * COUNTER_NAMES. `transfers`, `service`, `anonymous`, `not_subscribed` are not errors. */
typedef struct {
    uint32_t transfers;        /* transfers delivered */
    uint32_t not_extended;     /* standard, remote or error frame */
    uint32_t empty_frame;      /* DLC 0: no tail byte */
    uint32_t service;          /* service frame, ignored */
    uint32_t anonymous;        /* anonymous message frame (source 0), ignored */
    uint32_t own_node;         /* frame from our own node ID (a bus echo) */
    uint32_t unknown_type;     /* message type ID this receiver does not know */
    uint32_t not_subscribed;   /* known type nobody here listens to */
    uint32_t missing_start;    /* continuation without its transfer in progress */
    uint32_t unexpected_start; /* start frame while a transfer was in progress (old dropped) */
    uint32_t bad_toggle;       /* toggle bit out of sequence */
    uint32_t bad_length;       /* frame over 8 bytes, short non-last frame, or a payload length the type cannot have */
    uint32_t oversize;         /* payload beyond the type's maximum */
    uint32_t bad_crc;          /* transfer CRC mismatch */
    uint32_t timeout;          /* not completed within DC_TRANSFER_TIMEOUT_US of its start */
} dc_rx_counters;

#define DC_RX_COUNTER_COUNT (sizeof(dc_rx_counters) / sizeof(uint32_t))
/* The counter names, in struct order (for hosts that read dc_rx_counters generically). */
extern const char *const dc_rx_counter_names[];

typedef struct {
    uint64_t start_us; /* time of the start frame: the timeout runs from here */
    uint16_t crc;      /* expected, from the start frame */
    uint8_t transfer_id;
    uint8_t next_toggle;
    uint8_t priority;
    uint8_t len;
    bool active;
    uint8_t payload[DC_RX_PAYLOAD_MAX];
} dc_rx_session;

typedef struct {
    uint8_t own_node_id; /* 0: none */
    uint8_t subscription_count;
    uint8_t known_count;
    uint16_t active_sessions; /* lets expire skip the scan when nothing is in progress */
    uint16_t known_ids[DC_RX_MAX_KNOWN];
    const dc_data_type *subscriptions[DC_RX_MAX_SUBSCRIPTIONS];
    dc_rx_counters counters;
    /* Caller-owned: one transfer in progress per (subscription, source node ID), at
     * sessions[subscription * 127 + source - 1]. Every source has its slot, so no traffic
     * pattern can starve another node's transfers (and the rules stay those of the
     * Python receiver, whose table is unbounded). */
    dc_rx_session *sessions;
    uint8_t single_payload[DC_FRAME_CHUNK_MAX];
} dc_rx;

/* Session slots a receiver with `subscription_count` subscriptions needs. */
#define DC_RX_SESSIONS_FOR(subscription_count) ((subscription_count) * DC_NODE_ID_MAX)

typedef struct {
    uint64_t start_us;      /* time of its first frame */
    const uint8_t *payload; /* borrowed from the dc_rx: valid until its next dc_rx_accept */
    size_t len;
    uint16_t data_type_id;
    uint8_t source_node_id;
    uint8_t transfer_id;
    uint8_t priority;
} dc_transfer;

/* Prepare a receiver listening to `subscriptions` (the descriptors must outlive it);
 * `known_ids` are further type IDs that are counted `not_subscribed` rather than
 * `unknown_type`. own_node_id 0 = no own ID. `sessions` is the caller's storage of
 * `session_capacity` >= DC_RX_SESSIONS_FOR(subscription_count) slots (56 bytes each),
 * borrowed for the receiver's life, as libcanard borrows its memory arena.
 * Returns DC_OK or DC_ERR_ARGUMENT (NULL, too little storage, more than
 * DC_RX_MAX_SUBSCRIPTIONS / DC_RX_MAX_KNOWN). O(storage). */
int dc_rx_init(dc_rx *rx, uint8_t own_node_id, const dc_data_type *const *subscriptions,
               size_t subscription_count, const uint16_t *known_ids, size_t known_count,
               dc_rx_session *sessions, size_t session_capacity);

/* Take one frame, by the rules of tests/vectors/README.md (a frame with len > 8 counts
 * `bad_length` and its data is not read). Returns DC_TRANSFER_DONE with *out filled,
 * DC_OK (in progress, or ignored by design), DC_ERR_DROPPED (rx->counters say why) or
 * DC_ERR_ARGUMENT. A clock that steps back times nothing out.
 * Cost: O(subscriptions + frame), plus O(transfer) for the CRC on a last frame. */
int dc_rx_accept(dc_rx *rx, uint64_t now_us, const dc_frame *frame, dc_transfer *out);

/* Abandon (count `timeout`) every transfer started more than DC_TRANSFER_TIMEOUT_US
 * before `now_us`. Cost: O(1) when nothing is in progress, else O(subscriptions * 127). */
void dc_rx_expire(dc_rx *rx, uint64_t now_us);

#endif
