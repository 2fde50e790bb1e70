/* IEEE 754 binary16 conversion, as DroneCAN's float16 fields need it.
 *
 * Both ESC node implementations must publish the same bits, so the rounding is
 * fixed here: round-to-nearest, ties-to-even, overflow to signed infinity, NaN kept
 * NaN (sign and the top 10 significand bits kept, as numpy does). No FPU or libm
 * needed: the conversion works on the bit pattern. */
#ifndef F16_H
#define F16_H

#include <stdint.h>

/* float32 -> float16 bits. Pure, constant cost (a few integer operations). */
uint16_t f16_from_f32(float value);

/* float16 bits -> float32 (exact: every float16 is a float32). Pure, constant cost. */
float f16_to_f32(uint16_t bits);

#endif
