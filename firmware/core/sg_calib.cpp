#include "sg_calib.h"

#include <math.h>

#include "sg_crc.h"

namespace {
// Exponent all ones is Inf or NaN. Checked on the bit pattern so -ffast-math or avr-libc's
// isfinite quirks cannot change the answer.
bool finite_f32(float value) {
    uint32_t bits;
    memcpy(&bits, &value, 4);
    return (bits & 0x7F800000ul) != 0x7F800000ul;
}
}  // namespace

float sg_calib_conductance(uint16_t counts) {
    return (float)counts / (float)(1024u - counts);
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
    if (force_n != force_n) return SG_FORCE_INVALID;
    // Single precision throughout, as on the ATmega (double is 32-bit there).
    const float mn = force_n * 1000.0f;
    if (mn >= 2147483647.0f) return INT32_MAX;
    if (mn <= -2147483647.0f) return INT32_MIN + 1;
    return (int32_t)roundf(mn);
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
    volatile float f = record->c3 * x;
    f = f + record->c2;
    f = f * x;
    f = f + record->c1;
    f = f * x;
    f = f + record->c0;
    return sg_calib_newtons_to_mn(f);
}

uint16_t sg_calib_record_image(const sg_calibration_record_t* record, uint8_t* image) {
    image[0] = SG_CALIBRATION_RECORD_VERSION;
    sg_calibration_record_encode(record, image + 1);
    const uint16_t crc = sg_crc16(image, 1u + SG_CALIBRATION_RECORD_FIELDS_SIZE);
    sg_put_u16(image + 1 + SG_CALIBRATION_RECORD_FIELDS_SIZE, crc);
    return crc;
}

bool sg_calib_record_parse(const uint8_t* image, sg_calibration_record_t* record, uint16_t* crc) {
    if (image[0] != SG_CALIBRATION_RECORD_VERSION) return false;
    const uint16_t stored = sg_get_u16(image + 1 + SG_CALIBRATION_RECORD_FIELDS_SIZE);
    if (sg_crc16(image, 1u + SG_CALIBRATION_RECORD_FIELDS_SIZE) != stored) return false;
    sg_calibration_record_decode(image + 1, SG_CALIBRATION_RECORD_FIELDS_SIZE, record);
    *crc = stored;
    return true;
}

uint16_t sg_settings_record_image(const sg_settings_record_t* record, uint8_t* image) {
    image[0] = SG_SETTINGS_RECORD_VERSION;
    sg_settings_record_encode(record, image + 1);
    const uint16_t crc = sg_crc16(image, 1u + SG_SETTINGS_RECORD_FIELDS_SIZE);
    sg_put_u16(image + 1 + SG_SETTINGS_RECORD_FIELDS_SIZE, crc);
    return crc;
}

bool sg_settings_record_parse(const uint8_t* image, sg_settings_record_t* record) {
    if (image[0] != SG_SETTINGS_RECORD_VERSION) return false;
    const uint16_t stored = sg_get_u16(image + 1 + SG_SETTINGS_RECORD_FIELDS_SIZE);
    if (sg_crc16(image, 1u + SG_SETTINGS_RECORD_FIELDS_SIZE) != stored) return false;
    sg_settings_record_decode(image + 1, SG_SETTINGS_RECORD_FIELDS_SIZE, record);
    return true;
}
