/* Bounded fuzz run: N seeded pseudo-random frames through a receiver subscribed to all
 * three types and through an ESC node, under ASan + UBSan (a memory or UB error aborts).
 * Frames are biased towards what reassembly branches on (our data types, valid tails,
 * mutated real transfers) so the random walk reaches deep states, and invariants are
 * checked after every frame. No clang/libFuzzer here, hence a plain program.
 *
 * usage: fuzz_frames N SEED */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dronecan_frame.h"
#include "esc_messages.h"
#include "esc_node.h"

static uint64_t rng_state;

static uint64_t next_u64(void) /* xorshift64*: small, seeded, reproducible */
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

static uint32_t below(uint32_t n) { return (uint32_t)(next_u64() % n); }

static int failures;
#define INVARIANT(cond)                                                                 \
    do {                                                                                \
        if (!(cond)) {                                                                  \
            fprintf(stderr, "fuzz: invariant broken at frame %lu: %s\n", (unsigned long)i, #cond); \
            failures++;                                                                 \
        }                                                                               \
    } while (0)

static const uint16_t type_ids[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID, 1031u, 0u};

/* A recently encoded real transfer, replayed frame by frame with occasional mutations. */
static dc_frame replay[6];
static int replay_len;
static int replay_at;

static void new_replay(void)
{
    uint8_t payload[ESC_RAW_COMMAND_MAX_BYTES];
    const uint16_t type = type_ids[below(3u)];
    size_t len = type == ESC_RAW_COMMAND_ID ? below(36u) : type == ESC_STATUS_ID ? 14u : 7u;
    for (size_t k = 0; k < len; k++) {
        payload[k] = (uint8_t)next_u64();
    }
    const uint8_t source = (uint8_t)(1u + below(4u)); /* few sources: transfers collide */
    const uint64_t signature = type == ESC_RAW_COMMAND_ID ? ESC_RAW_COMMAND_SIGNATURE
                             : type == ESC_STATUS_ID      ? ESC_STATUS_SIGNATURE
                                                          : NODE_STATUS_SIGNATURE;
    replay_len = dc_encode_transfer(dc_message_id((uint8_t)below(32u), type, source), (uint8_t)below(32u), signature,
                                    payload, len, replay, 6u);
    replay_at = 0;
}

static dc_frame random_frame(void)
{
    dc_frame f;
    memset(&f, 0, sizeof f);
    const uint32_t kind = below(10u);
    if (kind < 6u) {
        if (replay_at >= replay_len) {
            new_replay();
        }
        f = replay[replay_at++];
        if (below(8u) == 0u) { /* flip a bit somewhere */
            f.data[below(DC_FRAME_DATA_MAX)] ^= (uint8_t)(1u << below(8u));
        }
        if (below(16u) == 0u) {
            replay_at = (int)below((uint32_t)replay_len + 1u); /* skip or repeat frames */
        }
        return f;
    }
    f.id = DC_CAN_FRAME_EFF | ((uint32_t)below(32u) << 24) | ((uint32_t)type_ids[below(5u)] << 8) |
           (below(4u) == 0u ? (uint32_t)next_u64() & 0xFFu : 1u + below(4u));
    if (below(20u) == 0u) {
        f.id = (uint32_t)next_u64(); /* anything, flags included */
    }
    f.len = (uint8_t)(below(12u) == 0u ? below(256u) : below(DC_FRAME_DATA_MAX + 1u));
    for (size_t k = 0; k < DC_FRAME_DATA_MAX; k++) {
        f.data[k] = (uint8_t)next_u64();
    }
    return f;
}

static void telemetry(void *user, int32_t duty_raw, esc_telemetry *out)
{
    (void)user;
    out->voltage_v = 16.0f;
    out->current_a = (float)duty_raw * 0.01f;
    out->temperature_k = 300.0f;
    out->rpm = duty_raw * 50;
}

static void set_duty(void *user, int32_t duty_raw)
{
    int32_t *seen = user;
    *seen = duty_raw;
}

static uint32_t counter_sum(const dc_rx_counters *c)
{
    const uint32_t *v = &c->transfers;
    uint32_t sum = 0;
    for (size_t k = 0; k < DC_RX_COUNTER_COUNT; k++) {
        sum += v[k];
    }
    return sum;
}

static unsigned count_active(const dc_rx *rx)
{
    unsigned n = 0;
    for (size_t i = 0; i < DC_RX_SESSIONS_FOR((size_t)rx->subscription_count); i++) {
        n += rx->sessions[i].active;
    }
    return n;
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s N SEED\n", argv[0]);
        return 2;
    }
    const unsigned long n = strtoul(argv[1], NULL, 10);
    rng_state = strtoull(argv[2], NULL, 10) | 1u;

    static const dc_data_type *const types[] = {&esc_raw_command_type, &esc_status_type, &node_status_type};
    static const uint16_t known[] = {ESC_RAW_COMMAND_ID, ESC_STATUS_ID, NODE_STATUS_ID};
    static dc_rx rx;
    static dc_rx_session sessions[DC_RX_SESSIONS_FOR(3u)];
    static esc_node node;
    int32_t motor_duty = 0;
    const esc_hardware hw = {telemetry, set_duty};
    const esc_node_config cfg = esc_node_default_config(3u, 2u); /* node 3 is also a fuzzed source */
    if (dc_rx_init(&rx, 40u, types, 3u, known, 3u, sessions, DC_RX_SESSIONS_FOR(3u)) != DC_OK || esc_node_init(&node, &cfg, &hw, &motor_duty, 0u) != ESC_NODE_OK) {
        return 1;
    }
    uint64_t now_us = 0;
    unsigned long delivered = 0, published = 0;
    for (unsigned long i = 0; i < n; i++) {
        now_us += below(8u) == 0u ? below(3000000u) : below(2000u);
        const dc_frame f = random_frame();
        const uint32_t before = counter_sum(&rx.counters);
        const unsigned active_before = rx.active_sessions;
        dc_transfer t;
        const int rc = dc_rx_accept(&rx, now_us, &f, &t);
        const uint32_t grew = counter_sum(&rx.counters) - before;
        INVARIANT(rc == DC_TRANSFER_DONE || rc == DC_OK || rc == DC_ERR_DROPPED);
        if (rc == DC_TRANSFER_DONE) {
            delivered++;
            const dc_data_type *type = t.data_type_id == ESC_RAW_COMMAND_ID ? types[0]
                                     : t.data_type_id == ESC_STATUS_ID      ? types[1]
                                                                            : types[2];
            INVARIANT(t.len <= type->max_payload_bytes && type->length_ok(t.len));
        }
        /* Every frame lands in one counter or continues a transfer in progress; a timeout
         * or an unexpected start found on the way adds one more. */
        INVARIANT(grew <= 2u && (grew >= 1u || rc == DC_OK));
        INVARIANT(rx.active_sessions <= active_before + 1u);
        INVARIANT(rx.active_sessions == count_active(&rx));

        (void)esc_node_on_frame(&node, now_us, &f);
        if (below(4u) == 0u) {
            dc_frame out[ESC_NODE_MAX_FRAMES_PER_POLL];
            const int k = esc_node_poll(&node, now_us, out, ESC_NODE_MAX_FRAMES_PER_POLL);
            INVARIANT(k >= 0 && k <= (int)ESC_NODE_MAX_FRAMES_PER_POLL);
            for (int j = 0; j < k; j++) {
                INVARIANT(out[j].len >= 1u && out[j].len <= DC_FRAME_DATA_MAX);
            }
            published += (unsigned long)k;
            INVARIANT(motor_duty == node.duty_raw);
        }
        INVARIANT(node.duty_raw >= -ESC_DUTY_MAX && node.duty_raw <= ESC_DUTY_MAX);
        INVARIANT(node.target_raw >= -ESC_DUTY_MAX && node.target_raw <= ESC_DUTY_MAX);
        INVARIANT(node.armed || node.target_raw == 0);
        if (failures > 10) {
            break;
        }
    }
    printf("fuzz: %lu frames (seed %s): %lu transfers delivered, node took %u commands, %u timeouts, "
           "published %lu frames, %d invariant failures\n",
           n, argv[2], delivered, (unsigned)node.counters.commands, (unsigned)node.counters.timeouts, published,
           failures);
    return failures ? 1 : 0;
}
