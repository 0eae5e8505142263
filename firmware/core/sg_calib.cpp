#include "sg_calib.h"

#include <math.h>
#include <string.h>

#include "sg_config.h"

#ifdef __AVR__
#include <avr/pgmspace.h>
#endif

namespace {
// Exponent all ones is Inf or NaN. Checked on the bit pattern so -ffast-math or avr-libc's
// isfinite quirks cannot change the answer.
bool finite_f32(float value) {
    uint32_t bits;
    memcpy(&bits, &value, 4);
    return (bits & 0x7F800000ul) != 0x7F800000ul;
}
}  // namespace

// g(c) for every 10-bit count, folded at compile time (correctly rounded, as numpy.float32
// divides in the host twin): a table read instead of two int-to-float conversions and a float
// division, about 650 cycles per sample on the ATmega. 4 KiB, in flash on AVR.
#define SG_G(c) ((float)(c) / (float)(1024u - (c)))
#define SG_G8(c) SG_G(c), SG_G(c + 1u), SG_G(c + 2u), SG_G(c + 3u), SG_G(c + 4u), SG_G(c + 5u), SG_G(c + 6u), SG_G(c + 7u)
#define SG_G64(c) SG_G8(c), SG_G8(c + 8u), SG_G8(c + 16u), SG_G8(c + 24u), SG_G8(c + 32u), SG_G8(c + 40u), SG_G8(c + 48u), SG_G8(c + 56u)
#define SG_G512(c) SG_G64(c), SG_G64(c + 64u), SG_G64(c + 128u), SG_G64(c + 192u), SG_G64(c + 256u), SG_G64(c + 320u), SG_G64(c + 384u), SG_G64(c + 448u)
#ifdef __AVR__
const float kConductance[SG_ADC_MAX + 1u] PROGMEM = {SG_G512(0u), SG_G512(512u)};
#else
const float kConductance[SG_ADC_MAX + 1u] = {SG_G512(0u), SG_G512(512u)};
#endif
#undef SG_G512
#undef SG_G64
#undef SG_G8
#undef SG_G
static_assert(sizeof kConductance == 4u * 1024u, "one entry per 10-bit count");

float sg_calib_conductance(uint16_t counts) {
    if (counts > SG_ADC_MAX) return (float)counts / (float)(1024u - counts);  // never from the ADC
#ifdef __AVR__
    return pgm_read_float(&kConductance[counts]);
#else
    return kConductance[counts];
#endif
}

void sg_calib_memo_clear(sg_calib_memo_t* memo) {
    for (uint16_t i = 0; i < SG_CALIB_MEMO_SIZE; ++i) memo->counts[i] = SG_CALIB_MEMO_EMPTY;
}

bool sg_calib_usable(const sg_calibration_record_t* record) {
    if (record->model != SG_MODEL_COUNTS_POLYNOMIAL && record->model != SG_MODEL_CONDUCTANCE_POLYNOMIAL) {
        return false;
    }
    if (record->tare_counts > SG_ADC_MAX) return false;
    return finite_f32(record->c0) && finite_f32(record->c1) && finite_f32(record->c2) &&
           finite_f32(record->c3);
}

int32_t sg_calib_newtons_to_mn(float force_n) {
    // Single precision throughout, as on the ATmega (double is 32-bit there).
    const float mn = force_n * 1000.0f;
    // Classified on the bit pattern, not with float compares (~50 cycles each on the ATmega):
    // 2147483647.0f rounds to 2^31, so |mn| >= 2^31 is a biased exponent >= 158 (Inf included).
    uint32_t bits;
    memcpy(&bits, &mn, 4);
    const uint32_t magnitude = bits & 0x7FFFFFFFul;
    if (magnitude > 0x7F800000ul) return SG_FORCE_INVALID;  // NaN (force_n NaN, or Inf * 0)
    if (magnitude >= 0x4F000000ul) return (bits & 0x80000000ul) ? INT32_MIN + 1 : INT32_MAX;
    // |mn| < 2^31 here, so round-half-away-from-zero fits a long (32-bit on AVR) exactly.
    return (int32_t)lroundf(mn);
}

int32_t sg_calib_force_mn(const sg_calibration_record_t* record, bool valid, uint16_t counts) {
    if (!valid || record->tare_counts > SG_ADC_MAX) return SG_FORCE_INVALID;
    return sg_calib_force_mn_tared(record, counts, sg_calib_conductance(record->tare_counts));
}

int32_t sg_calib_force_mn_tared(const sg_calibration_record_t* record, uint16_t counts,
                                float tare_conductance) {
    if (counts > SG_ADC_MAX) return SG_FORCE_INVALID;
    float x;
    switch (record->model) {
        case SG_MODEL_COUNTS_POLYNOMIAL:
            x = (float)((int16_t)counts - (int16_t)record->tare_counts);
            break;
        case SG_MODEL_CONDUCTANCE_POLYNOMIAL:
            x = sg_calib_conductance(counts) - tare_conductance;
            break;
        default:
            return SG_FORCE_INVALID;
    }
    if (!finite_f32(x)) return SG_FORCE_INVALID;
    // Each step is stored to a float so an FMA or excess precision cannot change the rounding.
    // The ATmega has neither, and the stack round trips cost ~60 cycles, so only the host build
    // forces them.
#ifdef __AVR__
    float f = record->c3 * x;
#else
    volatile float f = record->c3 * x;
#endif
    f = f + record->c2;
    f = f * x;
    f = f + record->c1;
    f = f * x;
    f = f + record->c0;
    return sg_calib_newtons_to_mn(f);
}
