/* IEEE 754 binary16 conversion for DroneCAN's float16 fields.
 *
 * Both ESC node implementations must publish the same bits, and a real DroneCAN
 * receiver (libcanard, libuavcan, pydronecan) must read what it expects, so this is
 * libcanard's own algorithm (canardConvertNativeFloatToFloat16, F. Giesen's "fast3"):
 * it rounds ties AWAY FROM ZERO, not to even; overflow and infinity give 0x7C00, NaN
 * gives 0x7FFF, the sign is kept. It needs IEEE float32 arithmetic with subnormals
 * (no flush-to-zero), as every host compiler gives without -ffast-math. */
#ifndef F16_H
#define F16_H

#include <stdint.h>

/* float32 -> float16 bits (no saturation: that is the DSDL cast, see esc_messages.h).
 * Pure, constant cost: one float multiply and a few integer operations. */
uint16_t f16_from_f32(float value);

/* float16 bits -> float32, exact (libcanard's canardConvertFloat16ToNativeFloat).
 * Pure, constant cost. */
float f16_to_f32(uint16_t bits);

#endif
