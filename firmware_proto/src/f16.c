#include "f16.h"

#include <string.h>

/* memcpy is the portable way to reinterpret bits (no strict-aliasing UB). */
static uint32_t bits_of(float value)
{
    uint32_t bits;
    memcpy(&bits, &value, sizeof bits);
    return bits;
}

static float float_of(uint32_t bits)
{
    float value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

uint16_t f16_from_f32(float value)
{
    const uint32_t f32_inf = 255ul << 23;
    const uint32_t f16_inf = 31ul << 23;       /* half infinity, in float32 exponent position */
    const float magic = float_of(15ul << 23);  /* 2^-112: rebias the exponent from 127 to 15 */
    const uint32_t round_mask = 0xFFFFF000ul; /* ~0xFFF in 32 bits */

    uint32_t u = bits_of(value);
    const uint32_t sign = u & 0x80000000ul;
    u ^= sign;
    uint16_t out;
    if (u >= f32_inf) {
        out = u > f32_inf ? 0x7FFFu : 0x7C00u;
    } else {
        /* Dropping the low 12 bits and adding 0x1000 afterwards rounds the 13 discarded
         * bits half away from zero; the multiply lets the FPU produce half subnormals. */
        u &= round_mask;
        u = bits_of(float_of(u) * magic);
        u -= round_mask;
        if (u > f16_inf) {
            u = f16_inf;
        }
        out = (uint16_t)(u >> 13);
    }
    return (uint16_t)(out | (sign >> 16));
}

float f16_to_f32(uint16_t bits)
{
    const float magic = float_of((254ul - 15ul) << 23);      /* 2^112 */
    const float was_inf_nan = float_of((127ul + 16ul) << 23); /* 2^16: beyond any finite half */
    uint32_t u = ((uint32_t)bits & 0x7FFFu) << 13;
    float value = float_of(u) * magic;
    u = bits_of(value);
    if (value >= was_inf_nan) {
        u |= 255ul << 23;
    }
    u |= ((uint32_t)bits & 0x8000u) << 16;
    return float_of(u);
}
