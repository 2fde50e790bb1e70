#include "f16.h"

#include <string.h>

static uint32_t bits_of(float value)
{
    uint32_t bits;
    memcpy(&bits, &value, sizeof bits); /* the defined way to reinterpret (no aliasing UB) */
    return bits;
}

static float float_of(uint32_t bits)
{
    float value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

/* Shift a significand right by `shift` bits rounding to nearest, ties to even. */
static uint32_t shift_round_even(uint32_t significand, unsigned shift)
{
    const uint32_t half = 1u << (shift - 1u);
    const uint32_t rest = significand & ((1u << shift) - 1u);
    uint32_t out = significand >> shift;
    if (rest > half || (rest == half && (out & 1u) != 0u)) {
        out += 1u;
    }
    return out;
}

uint16_t f16_from_f32(float value)
{
    const uint32_t f = bits_of(value);
    const uint16_t sign = (uint16_t)((f >> 16) & 0x8000u);
    const int32_t exponent = (int32_t)((f >> 23) & 0xFFu); /* biased by 127 */
    const uint32_t fraction = f & 0x007FFFFFu;

    if (exponent == 0xFF) {
        if (fraction == 0u) {
            return (uint16_t)(sign | 0x7C00u);
        }
        /* Keep the payload's top bits but never let a NaN become an infinity. */
        uint16_t nan_fraction = (uint16_t)(fraction >> 13);
        if (nan_fraction == 0u) {
            nan_fraction = 1u;
        }
        return (uint16_t)(sign | 0x7C00u | nan_fraction);
    }

    const int32_t half_exponent = exponent - 127 + 15;
    if (half_exponent >= 0x1F) {
        return (uint16_t)(sign | 0x7C00u); /* too large even before rounding */
    }
    if (half_exponent <= 0) {
        /* Subnormal half (or zero): the value is significand * 2^-24. Below 2^-25 it
         * rounds to zero; the implicit bit takes part only for normal floats. */
        if (half_exponent < -10) {
            return sign;
        }
        const uint32_t significand = fraction | 0x00800000u;
        /* A carry into bit 10 yields the smallest normal half: still the right bits. */
        return (uint16_t)(sign | shift_round_even(significand, (unsigned)(14 - half_exponent)));
    }
    /* Normal: a rounding carry out of the fraction bumps the exponent, and from the
     * largest exponent it reaches 0x7C00 = infinity, which is the correct overflow. */
    const uint32_t rounded = ((uint32_t)half_exponent << 10) + shift_round_even(fraction, 13u);
    return (uint16_t)(sign | rounded);
}

float f16_to_f32(uint16_t bits)
{
    const uint32_t sign = ((uint32_t)bits & 0x8000u) << 16;
    const uint32_t exponent = ((uint32_t)bits >> 10) & 0x1Fu;
    uint32_t fraction = (uint32_t)bits & 0x03FFu;

    if (exponent == 0x1Fu) {
        return float_of(sign | 0x7F800000u | (fraction << 13));
    }
    if (exponent == 0u) {
        if (fraction == 0u) {
            return float_of(sign);
        }
        /* Normalise the subnormal: shift until the implicit bit appears. */
        uint32_t e = 127u - 15u + 1u;
        while ((fraction & 0x0400u) == 0u) {
            fraction <<= 1;
            e -= 1u;
        }
        return float_of(sign | (e << 23) | ((fraction & 0x03FFu) << 13));
    }
    return float_of(sign | ((exponent + 127u - 15u) << 23) | (fraction << 13));
}
