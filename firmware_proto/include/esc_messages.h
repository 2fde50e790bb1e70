/* The three DSDL messages the ESC node speaks, serialised as DroneCAN (UAVCAN v0) does:
 * fields packed back to back, bit streams filled from each byte's most significant bit,
 * multi-byte values little-endian, `saturated` fields clamped on encode.
 *
 * Data type IDs and signatures come from the `dronecan` package's DSDL (1.0.27):
 *   python -c "import dronecan as d; t = d.uavcan.equipment.esc.RawCommand;
 *              print(t.default_dtid, hex(t.get_data_type_signature()))" */
#ifndef ESC_MESSAGES_H
#define ESC_MESSAGES_H

#include <stddef.h>
#include <stdint.h>

#include "dronecan_frame.h"

/* uavcan.equipment.esc.RawCommand: saturated int14[<=20] cmd */
#define ESC_RAW_COMMAND_ID 1030u
#define ESC_RAW_COMMAND_SIGNATURE 0x217F5C87D7EC951DULL
#define ESC_RAW_COMMAND_MAX_CMDS 20u
#define ESC_RAW_COMMAND_MAX_BYTES 35u /* ceil(20 * 14 / 8) */
#define ESC_CMD_MIN (-8192)
#define ESC_CMD_MAX 8191

/* uavcan.equipment.esc.Status: uint32 error_count, float16 voltage, current, temperature,
 * int18 rpm, uint7 power_rating_pct, uint5 esc_index (110 bits) */
#define ESC_STATUS_ID 1034u
#define ESC_STATUS_SIGNATURE 0xA9AF28AEA2FBB254ULL
#define ESC_STATUS_BYTES 14u

/* uavcan.protocol.NodeStatus: uint32 uptime_sec, uint2 health, uint3 mode, uint3 sub_mode,
 * uint16 vendor_specific_status_code (56 bits) */
#define NODE_STATUS_ID 341u
#define NODE_STATUS_SIGNATURE 0x0F0868D0C1A7C6F1ULL
#define NODE_STATUS_BYTES 7u

#define FLOAT16_MAX 65504.0f

/* Transport descriptors of the three types (for dc_rx_init and dc_encode_transfer). */
extern const dc_data_type esc_raw_command_type;
extern const dc_data_type esc_status_type;
extern const dc_data_type node_status_type;

enum { ESC_MSG_OK = 0, ESC_MSG_ERR_ARGUMENT = -1, ESC_MSG_ERR_LENGTH = -2 };

typedef struct {
    uint8_t len; /* 0..ESC_RAW_COMMAND_MAX_CMDS */
    int16_t cmd[ESC_RAW_COMMAND_MAX_CMDS];
} esc_raw_command;

typedef struct {
    uint32_t error_count;
    float voltage_v;     /* float16 on the wire: saturated to +-65504 (NaN passes), then f16.h */
    float current_a;
    float temperature_k;
    int32_t rpm;         /* saturated to int18 */
    uint8_t power_rating_pct; /* saturated to 127 */
    uint8_t esc_index;        /* saturated to 31 */
} esc_status;

typedef struct {
    uint32_t uptime_sec;
    uint8_t health; /* 0 OK, 1 WARNING, 2 ERROR, 3 CRITICAL */
    uint8_t mode;   /* 0 OPERATIONAL */
    uint8_t sub_mode;
    uint16_t vendor_specific_status_code;
} node_status;

/* Encoders write the payload into `buf` (capacity given) and return its length in bytes,
 * or ESC_MSG_ERR_ARGUMENT (NULL, cmd->len > 20) / ESC_MSG_ERR_LENGTH (buf too small).
 * RawCommand uses the tail array optimisation: no length prefix, ceil(14 n / 8) bytes.
 * Out-of-range values saturate. Pure, O(payload). */
int esc_raw_command_encode(const esc_raw_command *msg, uint8_t *buf, size_t capacity);
int esc_status_encode(const esc_status *msg, uint8_t *buf, size_t capacity);
int node_status_encode(const node_status *msg, uint8_t *buf, size_t capacity);

/* Decoders return ESC_MSG_OK, ESC_MSG_ERR_ARGUMENT (NULL) or ESC_MSG_ERR_LENGTH (a
 * length the type cannot have, the same rule as the descriptors' length_ok: RawCommand
 * 0..35 bytes whose padding is under 8 bits, Status exactly 14, NodeStatus exactly 7).
 * RawCommand: n = floor(8 len / 14) commands, sign-extended. Pure, O(payload). */
int esc_raw_command_decode(const uint8_t *buf, size_t len, esc_raw_command *out);
int esc_status_decode(const uint8_t *buf, size_t len, esc_status *out);
int node_status_decode(const uint8_t *buf, size_t len, node_status *out);

#endif
