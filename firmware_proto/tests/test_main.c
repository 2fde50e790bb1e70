/* Host unit tests of the firmware modules, then the shared vectors (tests/vectors via
 * build/vectors.inc). Built with ASan + UBSan; exits non-zero on any failed CHECK. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "dronecan_frame.h"
#include "esc_messages.h"
#include "esc_node.h"
#include "escfw_api.h"
#include "f16.h"

/* ---- the generated vectors' shapes ---- */
typedef struct {
    uint32_t id;
    uint8_t len;
    uint8_t data[64];
} vec_frame;
typedef struct {
    const char *name;
    uint32_t f32_bits;
    uint16_t f16_bits;
    uint16_t f16_saturated_bits;
    uint32_t decoded_bits;
    int decoded_nan;
} vec_float16;
typedef struct {
    const char *name;
    uint16_t data_type_id;
    uint64_t signature;
    uint16_t crc_seed;
    uint8_t priority, source_node_id, transfer_id;
    size_t payload_len;
    uint8_t payload[40];
    size_t frame_count;
    vec_frame frames[8];
    size_t cmd_in_count;
    int32_t cmd_in[24];
    size_t cmd_count;
    int16_t cmd[20];
    int64_t in[7];  /* Status: error_count, 3 x float32 bits, rpm, power, index; NodeStatus: its 5 fields */
    int64_t out[7]; /* decoded, floats as float16 bits */
} vec_transfer;
typedef struct {
    uint64_t t_us;
    vec_frame frame;
} vec_timed_frame;
typedef struct {
    uint8_t source_node_id;
    uint16_t data_type_id;
    uint8_t transfer_id;
    size_t len;
    uint8_t payload[40];
} vec_delivery;
typedef struct {
    const char *name;
    uint8_t own_node_id;
    size_t subscribed_count;
    uint16_t subscribed[3];
    size_t frame_count;
    const vec_timed_frame *frames;
    uint64_t end_us;
    size_t transfer_count;
    const vec_delivery *transfers;
    uint32_t counters[15];
} vec_reassembly;

#include "vectors.inc"

#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

static uint32_t f32_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static float f32_of(uint32_t b)
{
    float v;
    memcpy(&v, &b, sizeof v);
    return v;
}

static dc_frame to_frame(const vec_frame *v)
{
    dc_frame f;
    memset(&f, 0, sizeof f);
    f.id = v->id;
    f.len = v->len;
    memcpy(f.data, v->data, v->len < DC_FRAME_DATA_MAX ? v->len : DC_FRAME_DATA_MAX);
    return f;
}

static const dc_data_type *type_of(uint16_t id)
{
    return id == ESC_RAW_COMMAND_ID ? &esc_raw_command_type
         : id == ESC_STATUS_ID      ? &esc_status_type
         : id == NODE_STATUS_ID     ? &node_status_type
                                    : NULL;
}

/* Session storage for the receivers of these tests (one receiver alive at a time). */
static dc_rx_session session_pool[DC_RX_SESSIONS_FOR(3u)];

static void rx_all(dc_rx *rx, uint8_t own)
{
    static const dc_data_type *const types[] = {&esc_raw_command_type, &esc_status_type, &node_status_type};
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    CHECK_EQ(dc_rx_init(rx, own, types, 3u, known, 3u, session_pool, COUNT(session_pool)), DC_OK);
}

/* ---- f16 ---- */

static void test_f16(void)
{
    CHECK_EQ(f16_from_f32(1.0f), 0x3C00);
    CHECK_EQ(f16_from_f32(-2.0f), 0xC000);
    CHECK_EQ(f16_from_f32(65504.0f), 0x7BFF);
    CHECK_EQ(f16_from_f32(65520.0f), 0x7C00);             /* the tie above the largest half */
    CHECK_EQ(f16_from_f32(f32_of(0x3F801000u)), 0x3C01);  /* a tie rounds away from zero... */
    CHECK_EQ(f16_from_f32(f32_of(0xBF801000u)), 0xBC01);  /* ...on both signs */
    CHECK_EQ(f16_from_f32(f32_of(0x3F800FFFu)), 0x3C00);  /* just below the tie */
    CHECK_EQ(f16_from_f32(5.9604645e-8f), 0x0001);        /* 2^-24, smallest subnormal */
    CHECK_EQ(f16_from_f32(f32_of(0x7F800000u)), 0x7C00);
    CHECK_EQ(f16_from_f32(f32_of(0x7FC00000u)), 0x7FFF);
    CHECK_EQ(f16_from_f32(f32_of(0xFF800001u)), 0xFFFF);
    CHECK_EQ(f16_from_f32(-0.0f), 0x8000);
    /* Every finite half survives the round trip through float32. */
    int bad = 0;
    for (uint32_t h = 0; h <= 0xFFFFu; h++) {
        if ((h & 0x7C00u) == 0x7C00u) {
            continue;
        }
        bad += f16_from_f32(f16_to_f32((uint16_t)h)) != h;
    }
    CHECK_EQ(bad, 0);
    CHECK(isinf(f16_to_f32(0x7C00u)) && f16_to_f32(0x7C00u) > 0.0f);
    CHECK(isnan(f16_to_f32(0x7E00u)));
    CHECK_EQ(f32_bits(f16_to_f32(0x0001u)), 0x33800000u);
}

/* ---- frames ---- */

static void test_crc_and_ids(void)
{
    CHECK_EQ(dc_crc16_add(0xFFFFu, (const uint8_t *)"123456789", 9u), 0x29B1);
    CHECK_EQ(dc_message_id(16u, 1030u, 10u), 0x9004060Aul);
    CHECK_EQ(dc_message_id(31u, 0xFFFFu, 127u), 0x9FFFFF7Ful);
    CHECK_EQ(dc_frame_count(0u), 1u);
    CHECK_EQ(dc_frame_count(7u), 1u);
    CHECK_EQ(dc_frame_count(8u), 2u);  /* 8 + CRC 2 = 10 bytes */
    CHECK_EQ(dc_frame_count(12u), 2u); /* 14 = exactly 2 x 7 */
    CHECK_EQ(dc_frame_count(13u), 3u);
    CHECK_EQ(dc_frame_count(35u), 6u);
}

static void test_encode_transfer_capacity(void)
{
    uint8_t payload[14] = {0};
    dc_frame out[3];
    CHECK_EQ(dc_encode_transfer(dc_message_id(16u, 1034u, 1u), 0u, ESC_STATUS_SIGNATURE, payload, 14u, out, 2u),
             DC_ERR_CAPACITY);
    CHECK_EQ(dc_encode_transfer(dc_message_id(16u, 1034u, 1u), 0u, ESC_STATUS_SIGNATURE, payload, 14u, out, 3u), 3);
    CHECK_EQ(dc_encode_transfer(0u, 0u, 0u, NULL, 3u, out, 3u), DC_ERR_ARGUMENT);
}

/* Encode 6 commands from each of 127 sources, start frames first: every source has its own
 * slot, so all 127 transfers complete (a pool with eviction would lose some). */
static void test_rx_every_source_has_a_slot(void)
{
    static dc_rx rx;
    rx_all(&rx, 0u);
    const uint8_t payload[11] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
    dc_frame frames[DC_NODE_ID_MAX][2];
    for (uint8_t s = 1; s <= DC_NODE_ID_MAX; s++) {
        CHECK_EQ(dc_encode_transfer(dc_message_id(16u, 1030u, s), s, ESC_RAW_COMMAND_SIGNATURE, payload, 11u,
                                    frames[s - 1], 2u),
                 2);
    }
    dc_transfer t;
    for (size_t s = 0; s < DC_NODE_ID_MAX; s++) {
        CHECK_EQ(dc_rx_accept(&rx, 10u, &frames[s][0], &t), DC_OK);
    }
    int done = 0;
    for (size_t s = 0; s < DC_NODE_ID_MAX; s++) {
        if (dc_rx_accept(&rx, 20u, &frames[s][1], &t) == DC_TRANSFER_DONE) {
            done += t.len == 11u && t.source_node_id == s + 1u && t.start_us == 10u && memcmp(t.payload, payload, 11u) == 0;
        }
    }
    CHECK_EQ(done, 127);
    CHECK_EQ(rx.counters.transfers, 127u);
    CHECK_EQ(rx.active_sessions, 0u);
}

static void test_rx_clock_step_back_and_expire(void)
{
    static dc_rx rx;
    rx_all(&rx, 0u);
    const uint8_t payload[11] = {0};
    dc_frame frames[2];
    dc_transfer t;
    (void)dc_encode_transfer(dc_message_id(16u, 1030u, 5u), 0u, ESC_RAW_COMMAND_SIGNATURE, payload, 11u, frames, 2u);
    CHECK_EQ(dc_rx_accept(&rx, 5000000u, &frames[0], &t), DC_OK);
    dc_rx_expire(&rx, 1000u); /* a clock stepping back must not expire it */
    CHECK_EQ(rx.counters.timeout, 0u);
    dc_rx_expire(&rx, 7000000u); /* exactly the timeout: not yet (strictly greater) */
    CHECK_EQ(rx.counters.timeout, 0u);
    dc_rx_expire(&rx, 7000001u);
    CHECK_EQ(rx.counters.timeout, 1u);
    CHECK_EQ(dc_rx_accept(&rx, 7000002u, &frames[1], &t), DC_ERR_DROPPED);
    CHECK_EQ(rx.counters.missing_start, 1u);
}

static void test_rx_arguments(void)
{
    static dc_rx rx;
    const dc_data_type *too_many[DC_RX_MAX_SUBSCRIPTIONS + 1u] = {0};
    CHECK_EQ(dc_rx_init(&rx, 0u, too_many, DC_RX_MAX_SUBSCRIPTIONS + 1u, NULL, 0u, session_pool, COUNT(session_pool)),
             DC_ERR_ARGUMENT);
    CHECK_EQ(dc_rx_init(NULL, 0u, NULL, 0u, NULL, 0u, NULL, 0u), DC_ERR_ARGUMENT);
    const dc_data_type *const two[] = {&esc_raw_command_type, &esc_status_type};
    CHECK_EQ(dc_rx_init(&rx, 0u, two, 2u, NULL, 0u, session_pool, 2u * 127u - 1u), DC_ERR_ARGUMENT); /* too little */
    CHECK_EQ(dc_rx_init(&rx, 0u, two, 2u, NULL, 0u, session_pool, 2u * 127u), DC_OK);
    rx_all(&rx, 0u);
    dc_transfer t;
    CHECK_EQ(dc_rx_accept(&rx, 0u, NULL, &t), DC_ERR_ARGUMENT);
}

/* ---- messages ---- */

static void test_messages_round_trip(void)
{
    esc_raw_command in = {20u, {0}}, out;
    for (int i = 0; i < 20; i++) {
        in.cmd[i] = (int16_t)(i * 800 - 8000);
    }
    uint8_t buf[ESC_RAW_COMMAND_MAX_BYTES];
    CHECK_EQ(esc_raw_command_encode(&in, buf, sizeof buf), 35);
    CHECK_EQ(esc_raw_command_decode(buf, 35u, &out), ESC_MSG_OK);
    CHECK_EQ(out.len, 20u);
    CHECK(memcmp(in.cmd, out.cmd, sizeof in.cmd) == 0);
    CHECK_EQ(esc_raw_command_encode(&in, buf, 34u), ESC_MSG_ERR_LENGTH);
    in.len = 21u;
    CHECK_EQ(esc_raw_command_encode(&in, buf, sizeof buf), ESC_MSG_ERR_ARGUMENT);
    CHECK_EQ(esc_raw_command_decode(buf, 3u, &out), ESC_MSG_ERR_LENGTH); /* 24 bits: 1 item + 10 */
    CHECK_EQ(esc_raw_command_decode(buf, 36u, &out), ESC_MSG_ERR_LENGTH);
    CHECK_EQ(esc_raw_command_decode(NULL, 0u, &out), ESC_MSG_OK);
    CHECK_EQ(out.len, 0u);

    const node_status ns = {123456u, 1u, 0u, 0u, 0xBEEFu};
    node_status ns_out;
    uint8_t nbuf[NODE_STATUS_BYTES];
    CHECK_EQ(node_status_encode(&ns, nbuf, sizeof nbuf), 7);
    CHECK_EQ(node_status_decode(nbuf, 7u, &ns_out), ESC_MSG_OK);
    CHECK(ns_out.uptime_sec == 123456u && ns_out.health == 1u && ns_out.vendor_specific_status_code == 0xBEEFu);
    CHECK_EQ(node_status_decode(nbuf, 6u, &ns_out), ESC_MSG_ERR_LENGTH);
}

/* ---- the node ---- */

typedef struct {
    int set_calls;
    int32_t set_duty;
    int reads;
    int32_t read_duty;
} fake_motor;

static void motor_telemetry(void *user, int32_t duty_raw, esc_telemetry *out)
{
    fake_motor *m = user;
    m->reads++;
    m->read_duty = duty_raw;
    out->voltage_v = 16.0f;
    out->current_a = (float)duty_raw / 1000.0f;
    out->temperature_k = 300.0f;
    out->rpm = duty_raw * 100; /* beyond int18 at high duty: saturates */
}

static void motor_set(void *user, int32_t duty_raw)
{
    fake_motor *m = user;
    m->set_calls++;
    m->set_duty = duty_raw;
}

static const esc_hardware motor_hw = {motor_telemetry, motor_set};

#define NODE_ID 21u
#define GATEWAY 10u

/* Send one RawCommand to the node, all frames at now_us. */
static void command(esc_node *node, uint64_t now_us, uint8_t source, const int16_t *cmd, size_t n, uint8_t tid)
{
    dc_frame frames[6];
    esc_raw_command msg;
    msg.len = (uint8_t)n;
    memcpy(msg.cmd, cmd, n * sizeof cmd[0]);
    uint8_t payload[ESC_RAW_COMMAND_MAX_BYTES];
    const int len = esc_raw_command_encode(&msg, payload, sizeof payload);
    const int count = dc_encode_transfer(dc_message_id(16u, 1030u, source), tid, ESC_RAW_COMMAND_SIGNATURE, payload,
                                         (size_t)len, frames, 6u);
    for (int i = 0; i < count; i++) {
        CHECK_EQ(esc_node_on_frame(node, now_us, &frames[i]), ESC_NODE_OK);
    }
}

static void command_all(esc_node *node, uint64_t now_us, int16_t value, uint8_t tid)
{
    const int16_t cmd[6] = {value, value, value, value, value, value};
    command(node, now_us, GATEWAY, cmd, 6u, tid);
}

static int poll(esc_node *node, uint64_t now_us, dc_frame *out)
{
    return esc_node_poll(node, now_us, out, ESC_NODE_MAX_FRAMES_PER_POLL);
}

static void test_node_arming_and_ramp(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    const esc_node_config cfg = esc_node_default_config(NODE_ID, 2u);
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 1000u), ESC_NODE_OK);
    CHECK_EQ(poll(&node, 1000u, out), 4); /* Status (3) + NodeStatus (1) at the start time */
    command_all(&node, 2000u, 0, 0u);     /* zero does not arm */
    CHECK(!node.armed);
    CHECK_EQ(node.counters.commands, 1u);
    command_all(&node, 3000u, 4000, 1u);
    CHECK(node.armed);
    CHECK_EQ(node.target_raw, 4000);
    CHECK_EQ(node.duty_raw, 0); /* the ramp runs in poll only */
    /* 32764 raw/s: 10 ms -> 327 raw with 640 000 of the next unit kept in the accumulator. */
    CHECK_EQ(poll(&node, 11000u, out), 0);
    CHECK_EQ(node.duty_raw, 327);
    CHECK_EQ(node.ramp_accumulator, 640000u);
    CHECK_EQ(poll(&node, 21000u, out), 0);
    CHECK_EQ(node.duty_raw, 655); /* 327.64 * 2 = 655.28 */
    CHECK_EQ(motor.set_calls, 2);
    CHECK_EQ(motor.set_duty, 655);
    /* 0.2 s more reaches the target exactly; the accumulator is then cleared. */
    CHECK_EQ(poll(&node, 300000u, out), 3); /* the Status due since 101 000 */
    CHECK_EQ(node.duty_raw, 4000);
    CHECK_EQ(node.ramp_accumulator, 0u);
    command_all(&node, 300001u, 0, 2u); /* zero keeps an armed node armed and ramps down */
    CHECK(node.armed);
    CHECK_EQ(poll(&node, 310001u, out), 3); /* catching up: the one due at 201 000 */
    CHECK_EQ(node.duty_raw, 4000 - 327);
}

/* A ramp rate times a long gap beyond 64 bits reaches the target, as the exact sum would. */
static void test_node_ramp_overflow(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    esc_node_config cfg = esc_node_default_config(NODE_ID, 0u);
    cfg.ramp_rate_raw_per_s = UINT64_MAX / 3u;
    cfg.command_timeout_us = UINT64_MAX;
    cfg.status_period_us = UINT64_MAX / 2u;
    cfg.node_status_period_us = UINT64_MAX / 2u;
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 0u), ESC_NODE_OK);
    (void)poll(&node, 0u, out);
    command_all(&node, 1u, -8191, 0u);
    CHECK_EQ(poll(&node, 2u, out), 0); /* 2 us x rate: about 1.2e13 raw, no overflow yet */
    CHECK_EQ(node.duty_raw, -8191);
    command_all(&node, 3u, 8191, 1u);
    CHECK_EQ(poll(&node, 1000000003u, out), 0); /* 1e9 us x rate overflows: full step */
    CHECK_EQ(node.duty_raw, 8191);
    CHECK_EQ(node.ramp_accumulator, 0u);
}

static void test_node_timeout(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    const esc_node_config cfg = esc_node_default_config(NODE_ID, 0u);
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 0u), ESC_NODE_OK);
    (void)poll(&node, 0u, out);
    command_all(&node, 10u, 8191, 0u);
    (void)poll(&node, 250010u, out);
    CHECK_EQ(node.duty_raw, 8191);
    (void)poll(&node, 500009u, out); /* 499 999 us after the command: still armed */
    CHECK(node.armed);
    (void)poll(&node, 500010u, out); /* exactly the timeout: duty 0 at once */
    CHECK(!node.armed);
    CHECK_EQ(node.duty_raw, 0);
    CHECK_EQ(node.counters.timeouts, 1u);
    CHECK_EQ(motor.set_duty, 0);
    (void)poll(&node, 900000u, out);
    CHECK_EQ(node.counters.timeouts, 1u); /* once per timeout, not per poll */
    /* NodeStatus at 1 s says WARNING; Status carries error_count 1. */
    int n = poll(&node, 1000000u, out);
    CHECK_EQ(n, 4);
    CHECK_EQ(out[3].data[4] >> 6, 1); /* health: the top 2 bits after uptime */
    CHECK_EQ(out[0].data[2], 1u);     /* error_count LSB, after the 2 CRC bytes */
    /* Re-arming clears the warning. */
    command_all(&node, 1600000u, -100, 1u);
    CHECK(node.armed);
    n = poll(&node, 2000000u, out);
    CHECK_EQ(n, 4);
    CHECK_EQ(out[3].data[4] >> 6, 0);
}

static void test_node_command_rules(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    esc_node_config cfg = esc_node_default_config(NODE_ID, 5u);
    esc_node_allow_source(&cfg, GATEWAY);
    esc_node_allow_source(&cfg, 127u);
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 0u), ESC_NODE_OK);
    const int16_t four[4] = {100, 100, 100, 100};
    command(&node, 10u, GATEWAY, four, 4u, 0u); /* no element 5 */
    CHECK_EQ(node.counters.short_command, 1u);
    CHECK_EQ(node.counters.commands, 0u);
    const int16_t six[6] = {0, 0, 0, 0, 0, -8192};
    command(&node, 20u, 11u, six, 6u, 0u); /* not on the allow-list */
    CHECK_EQ(node.counters.unexpected_source, 1u);
    CHECK(!node.armed);
    command(&node, 30u, GATEWAY, six, 6u, 1u);
    CHECK_EQ(node.counters.out_of_range, 1u);
    CHECK_EQ(node.target_raw, -8191);
    command(&node, 40u, NODE_ID, six, 6u, 2u); /* our own frames (a bus echo) */
    CHECK_EQ(node.rx.counters.own_node, 2u);
    CHECK_EQ(node.counters.commands, 1u);
}

static void test_node_publication_schedule(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    const esc_node_config cfg = esc_node_default_config(NODE_ID, 3u);
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 5000000u), ESC_NODE_OK);
    CHECK_EQ(esc_node_poll(&node, 4999999u, out, 4u), 0); /* before the start: nothing due */
    CHECK_EQ(esc_node_poll(&node, 5000000u, out, 3u), ESC_NODE_ERR_CAPACITY);
    CHECK_EQ(motor.reads, 0);
    CHECK_EQ(poll(&node, 5000000u, out), 4);
    CHECK_EQ(out[0].id, dc_message_id(16u, 1034u, NODE_ID));
    CHECK_EQ(out[3].id, dc_message_id(16u, 341u, NODE_ID));
    CHECK_EQ(motor.reads, 1);
    CHECK_EQ(poll(&node, 5099999u, out), 0);
    /* A late poll publishes once and catches up one period per poll. */
    CHECK_EQ(poll(&node, 5350000u, out), 3);
    CHECK_EQ(poll(&node, 5350001u, out), 3);
    CHECK_EQ(poll(&node, 5350002u, out), 3);
    CHECK_EQ(poll(&node, 5350003u, out), 0);
    /* Transfer IDs count per type modulo 32: Status sent 4 times so far. */
    CHECK_EQ(node.status_transfer_id, 4u);
    for (int i = 0; i < 40; i++) {
        (void)poll(&node, 5400000u + (uint64_t)i * 100000u, out);
    }
    CHECK_EQ(node.status_transfer_id, (4u + 40u) % 32u);
    CHECK_EQ(node.node_status_transfer_id, 5u); /* at 5, 6, 7, 8, 9 s */

    esc_node_config bad = cfg;
    bad.node_id = 0u;
    CHECK_EQ(esc_node_init(&node, &bad, &motor_hw, &motor, 0u), ESC_NODE_ERR_ARGUMENT);
    bad = cfg;
    bad.esc_index = 20u;
    CHECK_EQ(esc_node_init(&node, &bad, &motor_hw, &motor, 0u), ESC_NODE_ERR_ARGUMENT);
    bad = cfg;
    bad.status_period_us = 0u;
    CHECK_EQ(esc_node_init(&node, &bad, &motor_hw, &motor, 0u), ESC_NODE_ERR_ARGUMENT);
}

static void test_node_status_content(void)
{
    static esc_node node;
    fake_motor motor = {0, 0, 0, 0};
    const esc_node_config cfg = esc_node_default_config(NODE_ID, 4u);
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
    CHECK_EQ(esc_node_init(&node, &cfg, &motor_hw, &motor, 0u), ESC_NODE_OK);
    (void)poll(&node, 0u, out);
    command_all(&node, 1u, -8191, 0u);
    (void)poll(&node, 300000u, out); /* full reverse; Status due at 0.1 s is sent now */
    CHECK_EQ(node.duty_raw, -8191);
    /* Reassemble the Status and check its fields. */
    static dc_rx rx;
    rx_all(&rx, 0u);
    dc_transfer t;
    int rc = DC_OK;
    for (int i = 0; i < 3; i++) {
        rc = dc_rx_accept(&rx, 300000u, &out[i], &t);
    }
    CHECK_EQ(rc, DC_TRANSFER_DONE);
    esc_status st;
    CHECK_EQ(esc_status_decode(t.payload, t.len, &st), ESC_MSG_OK);
    CHECK_EQ(st.power_rating_pct, 100u);
    CHECK_EQ(st.esc_index, 4u);
    CHECK_EQ(st.rpm, -131072); /* -819100 saturated to int18 */
    CHECK_EQ(motor.read_duty, -8191);
    CHECK(st.voltage_v == 16.0f && st.temperature_k == 300.0f);
    CHECK_EQ(f32_bits(st.current_a), f32_bits(f16_to_f32(f16_from_f32(-8.191f))));
}

/* ---- the shared vectors ---- */

#if VEC_HAVE_VECTORS
static void test_vectors_float16(void)
{
    for (size_t i = 0; i < COUNT(vec_float16_cases); i++) {
        const vec_float16 *v = &vec_float16_cases[i];
        const uint16_t got = f16_from_f32(f32_of(v->f32_bits));
        if (got != v->f16_bits) {
            fprintf(stderr, "float16 %s: got 0x%04x\n", v->name, got);
        }
        CHECK_EQ(got, v->f16_bits);
        const float back = f16_to_f32(v->f16_bits);
        CHECK(v->decoded_nan ? isnan(back) : f32_bits(back) == v->decoded_bits);
    }
    /* The saturated column through the Status encoder: voltage is the first float field. */
    for (size_t i = 0; i < COUNT(vec_float16_cases); i++) {
        const vec_float16 *v = &vec_float16_cases[i];
        const esc_status st = {0u, f32_of(v->f32_bits), 0.0f, 0.0f, 0, 0u, 0u};
        uint8_t buf[ESC_STATUS_BYTES];
        CHECK_EQ(esc_status_encode(&st, buf, sizeof buf), 14);
        CHECK_EQ(buf[4] | (buf[5] << 8), v->f16_saturated_bits);
    }
}

static void check_frames(const vec_transfer *v, const dc_frame *got, int n)
{
    CHECK_EQ(n, (int)v->frame_count);
    for (int i = 0; i < n && i < (int)v->frame_count; i++) {
        const int same = got[i].id == v->frames[i].id && got[i].len == v->frames[i].len &&
                         memcmp(got[i].data, v->frames[i].data, got[i].len) == 0;
        if (!same) {
            fprintf(stderr, "transfer %s: frame %d differs\n", v->name, i);
        }
        CHECK(same);
    }
}

static void test_vectors_transfers(void)
{
    CHECK_EQ(dc_crc16_add(0xFFFFu, (const uint8_t *)VEC_CRC_CHECK_ASCII, 9u), VEC_CRC_CHECK);
    for (size_t i = 0; i < COUNT(vec_transfer_cases); i++) {
        const vec_transfer *v = &vec_transfer_cases[i];
        const dc_data_type *type = type_of(v->data_type_id);
        CHECK(type != NULL && type->signature == v->signature);
        uint8_t seed_bytes[8];
        for (unsigned k = 0; k < 8u; k++) {
            seed_bytes[k] = (uint8_t)(v->signature >> (8u * k));
        }
        CHECK_EQ(dc_crc16_add(0xFFFFu, seed_bytes, 8u), v->crc_seed);
        uint8_t payload[ESC_RAW_COMMAND_MAX_BYTES];
        int len = -100;
        if (v->data_type_id == ESC_RAW_COMMAND_ID) {
            esc_raw_command msg;
            msg.len = (uint8_t)v->cmd_in_count;
            for (size_t k = 0; k < v->cmd_in_count; k++) {
                /* Inputs beyond int16 do not occur; the encoder saturates to int14. */
                msg.cmd[k] = (int16_t)v->cmd_in[k];
            }
            len = esc_raw_command_encode(&msg, payload, sizeof payload);
            esc_raw_command back;
            CHECK_EQ(esc_raw_command_decode(v->payload, v->payload_len, &back), ESC_MSG_OK);
            CHECK_EQ(back.len, v->cmd_count);
            CHECK(memcmp(back.cmd, v->cmd, v->cmd_count * sizeof v->cmd[0]) == 0);
        } else if (v->data_type_id == ESC_STATUS_ID) {
            const esc_status msg = {
                (uint32_t)v->in[0], f32_of((uint32_t)v->in[1]), f32_of((uint32_t)v->in[2]),
                f32_of((uint32_t)v->in[3]), (int32_t)v->in[4], (uint8_t)(v->in[5] > 255 ? 255 : v->in[5]),
                (uint8_t)v->in[6],
            };
            len = esc_status_encode(&msg, payload, sizeof payload);
            esc_status back;
            CHECK_EQ(esc_status_decode(v->payload, v->payload_len, &back), ESC_MSG_OK);
            CHECK_EQ(back.error_count, v->out[0]);
            CHECK_EQ(f16_from_f32(back.voltage_v), v->out[1]);
            CHECK_EQ(f16_from_f32(back.current_a), v->out[2]);
            CHECK_EQ(f16_from_f32(back.temperature_k), v->out[3]);
            CHECK_EQ(back.rpm, v->out[4]);
            CHECK_EQ(back.power_rating_pct, v->out[5]);
            CHECK_EQ(back.esc_index, v->out[6]);
        } else {
            const node_status msg = {(uint32_t)v->in[0], (uint8_t)v->in[1], (uint8_t)v->in[2], (uint8_t)v->in[3],
                                     (uint16_t)v->in[4]};
            len = node_status_encode(&msg, payload, sizeof payload);
            node_status back;
            CHECK_EQ(node_status_decode(v->payload, v->payload_len, &back), ESC_MSG_OK);
            CHECK(back.uptime_sec == v->out[0] && back.health == v->out[1] && back.mode == v->out[2] &&
                  back.sub_mode == v->out[3] && back.vendor_specific_status_code == v->out[4]);
        }
        CHECK_EQ(len, (int)v->payload_len);
        CHECK(len >= 0 && memcmp(payload, v->payload, (size_t)len) == 0);
        dc_frame frames[8];
        const int n = dc_encode_transfer(dc_message_id(v->priority, v->data_type_id, v->source_node_id),
                                         v->transfer_id, v->signature, payload, (size_t)(len < 0 ? 0 : len), frames, 8u);
        check_frames(v, frames, n);
    }
}

static void test_vectors_reassembly(void)
{
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    static dc_rx rx;
    CHECK_EQ(VEC_TRANSFER_TIMEOUT_US, DC_TRANSFER_TIMEOUT_US);
    CHECK_EQ(VEC_COUNTER_COUNT, DC_RX_COUNTER_COUNT);
    for (size_t i = 0; i < VEC_COUNTER_COUNT && i < DC_RX_COUNTER_COUNT; i++) {
        CHECK(strcmp(vec_counter_names[i], dc_rx_counter_names[i]) == 0);
    }
    for (size_t c = 0; c < COUNT(vec_reassembly_cases); c++) {
        const vec_reassembly *v = &vec_reassembly_cases[c];
        const dc_data_type *types[3];
        for (size_t k = 0; k < v->subscribed_count; k++) {
            types[k] = type_of(v->subscribed[k]);
        }
        CHECK_EQ(dc_rx_init(&rx, v->own_node_id, types, v->subscribed_count, known, 3u, session_pool,
                            COUNT(session_pool)),
                 DC_OK);
        size_t delivered = 0;
        int ok = 1;
        for (size_t f = 0; f < v->frame_count; f++) {
            const dc_frame frame = to_frame(&v->frames[f].frame);
            dc_transfer t;
            if (dc_rx_accept(&rx, v->frames[f].t_us, &frame, &t) != DC_TRANSFER_DONE) {
                continue;
            }
            if (delivered < v->transfer_count) {
                const vec_delivery *want = &v->transfers[delivered];
                ok &= t.source_node_id == want->source_node_id && t.data_type_id == want->data_type_id &&
                      t.transfer_id == want->transfer_id && t.len == want->len &&
                      memcmp(t.payload, want->payload, t.len) == 0;
            }
            delivered++;
        }
        dc_rx_expire(&rx, v->end_us);
        const uint32_t *got = &rx.counters.transfers;
        uint32_t counters[DC_RX_COUNTER_COUNT];
        memcpy(counters, got, sizeof counters);
        ok &= delivered == v->transfer_count && memcmp(counters, v->counters, sizeof counters) == 0;
        if (!ok) {
            fprintf(stderr, "reassembly %s: delivered %zu of %zu; counters", v->name, delivered, v->transfer_count);
            for (size_t k = 0; k < DC_RX_COUNTER_COUNT; k++) {
                fprintf(stderr, " %s=%u/%u", dc_rx_counter_names[k], (unsigned)counters[k], (unsigned)v->counters[k]);
            }
            fprintf(stderr, "\n");
        }
        CHECK(ok);
    }
}
#endif


/* The batch calls of escfw_api.h do what the single calls do: six nodes fed and polled one
 * call at a time and six fed and polled in batches end in the same state with the same frames. */
static void test_batch_calls(void)
{
    static esc_node alone[6], batched[6];
    fake_motor motors[2][6];
    esc_node *ptrs[6];
    memset(motors, 0, sizeof motors);
    for (uint8_t i = 0; i < 6u; i++) {
        const esc_node_config cfg = esc_node_default_config((uint8_t)(NODE_ID + i), i);
        CHECK_EQ(esc_node_init(&alone[i], &cfg, &motor_hw, &motors[0][i], 0u), ESC_NODE_OK);
        CHECK_EQ(esc_node_init(&batched[i], &cfg, &motor_hw, &motors[1][i], 0u), ESC_NODE_OK);
        ptrs[i] = &batched[i];
    }
    for (uint32_t step = 0; step < 300u; step++) {
        const uint64_t now_us = 10000u * step;
        const int16_t cmd[6] = {(int16_t)(step * 37u % 8000u), -4000, 0, 8191, -8191, (int16_t)step};
        dc_frame frames[8];
        esc_raw_command msg;
        msg.len = 6u;
        memcpy(msg.cmd, cmd, sizeof cmd);
        uint8_t payload[ESC_RAW_COMMAND_MAX_BYTES];
        const int len = esc_raw_command_encode(&msg, payload, sizeof payload);
        int count = dc_encode_transfer(dc_message_id(16u, 1030u, GATEWAY), (uint8_t)(step % 32u),
                                       ESC_RAW_COMMAND_SIGNATURE, payload, (size_t)len, frames, 6u);
        if (step % 7u == 3u) { /* now and then a frame lost, one too long (CAN FD), one from a node itself */
            count -= 1;
            frames[count].id = dc_message_id(16u, 1030u, NODE_ID + 2u);
            frames[count].len = 12u;
            frames[count + 1] = frames[0];
            frames[count + 1].id = dc_message_id(16u, 1030u, NODE_ID + 1u);
            count += 2;
        }
        const size_t n_live = step >= 100u && step < 150u ? 5u : 6u; /* the last one "dead" for a while */
        for (int f = 0; f < count; f++) {
            for (size_t i = 0; i < n_live; i++) {
                CHECK_EQ(escfw_node_on_frame(&alone[i], now_us, frames[f].id, frames[f].data,
                                             frames[f].len), ESC_NODE_OK);
            }
        }
        CHECK_EQ(escfw_nodes_on_frames(ptrs, n_live, now_us, frames, (size_t)count), ESC_NODE_OK);
        dc_frame want[6 * ESC_NODE_MAX_FRAMES_PER_POLL], got[6 * ESC_NODE_MAX_FRAMES_PER_POLL];
        uint8_t counts[6];
        int32_t duties[6];
        size_t total = 0;
        for (size_t i = 0; i < 6u; i++) {
            const int n = esc_node_poll(&alone[i], now_us, &want[total], ESC_NODE_MAX_FRAMES_PER_POLL);
            CHECK(n >= 0);
            total += (size_t)n;
        }
        CHECK_EQ(escfw_nodes_poll(ptrs, 6u, now_us, got, COUNT(got), counts, duties), (int)total);
        size_t sum = 0;
        for (size_t i = 0; i < 6u; i++) {
            sum += counts[i];
            CHECK_EQ(duties[i], alone[i].duty_raw);
        }
        CHECK_EQ(sum, total);
        for (size_t k = 0; k < total && k < COUNT(got); k++) { /* the bytes a frame carries (not its unused tail) */
            CHECK(want[k].id == got[k].id && want[k].len == got[k].len &&
                  memcmp(want[k].data, got[k].data, want[k].len) == 0);
        }
    }
    for (size_t i = 0; i < 6u; i++) {
        CHECK(memcmp(&alone[i].counters, &batched[i].counters, sizeof alone[i].counters) == 0);
        CHECK(memcmp(&alone[i].rx.counters, &batched[i].rx.counters, sizeof alone[i].rx.counters) == 0);
        CHECK_EQ(alone[i].duty_raw, batched[i].duty_raw);
        CHECK_EQ(motors[0][i].set_calls, motors[1][i].set_calls);
    }
    CHECK(alone[0].rx.counters.bad_length > 0u && alone[0].counters.commands > 250u);
    /* arguments: nothing touched on a refusal */
    dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL * 6];
    uint8_t counts[6];
    int32_t duties[6];
    esc_node *with_null[2] = {&batched[0], NULL};
    CHECK_EQ(escfw_nodes_on_frames(with_null, 2u, 0u, out, 1u), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_on_frames(ptrs, 6u, 0u, NULL, 1u), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_on_frames(ptrs, ESCFW_BATCH_MAX_NODES + 1u, 0u, out, 0u), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_poll(with_null, 2u, 0u, out, COUNT(out), counts, duties), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_poll(ptrs, 6u, 0u, NULL, COUNT(out), counts, duties), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_poll(ptrs, 6u, 0u, out, COUNT(out), counts, NULL), ESC_NODE_ERR_ARGUMENT);
    CHECK_EQ(escfw_nodes_poll(ptrs, 6u, 0u, out, COUNT(out) - 1u, counts, duties), ESC_NODE_ERR_CAPACITY);
    CHECK_EQ(escfw_nodes_poll(ptrs, 0u, 0u, out, 0u, counts, duties), 0);
    CHECK_EQ(escfw_nodes_on_frames(NULL, 0u, 0u, NULL, 0u), ESC_NODE_OK);
}

int main(void)
{
    test_f16();
    test_crc_and_ids();
    test_encode_transfer_capacity();
    test_rx_every_source_has_a_slot();
    test_rx_clock_step_back_and_expire();
    test_rx_arguments();
    test_messages_round_trip();
    test_node_arming_and_ramp();
    test_node_ramp_overflow();
    test_node_timeout();
    test_node_command_rules();
    test_node_publication_schedule();
    test_node_status_content();
    test_batch_calls();
#if VEC_HAVE_VECTORS
    test_vectors_float16();
    test_vectors_transfers();
    test_vectors_reassembly();
    printf("vectors: %zu float16, %zu transfers, %zu reassembly cases\n", COUNT(vec_float16_cases),
           COUNT(vec_transfer_cases), COUNT(vec_reassembly_cases));
#else
    printf("vectors: none found in tests/vectors (unit tests only)\n");
#endif
    printf("%s: %d checks, %d failed\n", check_failures ? "FAIL" : "ok", check_count, check_failures);
    return check_failures ? 1 : 0;
}
