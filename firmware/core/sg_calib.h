// Calibration math and the EEPROM record images (PROTOCOL.md section 3, "Calibration").
#pragma once
#include <stdint.h>

#include "protocol_generated.h"

#define SG_FORCE_INVALID INT32_MIN
#define SG_ADC_MAX 1023u

// Force in millinewtons for raw ADC counts; SG_FORCE_INVALID when `valid` is false.
int32_t sg_calib_force_mn(const sg_calibration_record_t* record, bool valid, uint16_t counts);
// The same with g(tare_counts) computed once: the device caches it, since it is the same float
// every sample and a float division costs the ATmega about 30 us.
int32_t sg_calib_force_mn_tared(const sg_calibration_record_t* record, uint16_t counts,
                                float tare_conductance);
// g(c) = c / (1024 - c) in single precision: proportional to the FlexiForce's conductance in a
// divider with the sensor on the supply side.
float sg_calib_conductance(uint16_t counts);

// Newtons to millinewtons: round half away from zero, clamped to [INT32_MIN + 1, INT32_MAX] so
// a huge negative force can never be mistaken for the invalid marker; NaN is invalid.
int32_t sg_calib_newtons_to_mn(float force_n);

// A record the firmware may put in force: a known, non-`none` model, finite coefficients and a
// tare inside the ADC range.
bool sg_calib_usable(const sg_calibration_record_t* record);

// EEPROM images: version byte, packed fields, crc16 (little-endian) over both.
// Returns the image's CRC. `image` holds SG_CALIBRATION_RECORD_SIZE bytes.
uint16_t sg_calib_record_image(const sg_calibration_record_t* record, uint8_t* image);
// Parses an image; false (record untouched) on a wrong version or CRC.
bool sg_calib_record_parse(const uint8_t* image, sg_calibration_record_t* record, uint16_t* crc);

uint16_t sg_settings_record_image(const sg_settings_record_t* record, uint8_t* image);
bool sg_settings_record_parse(const uint8_t* image, sg_settings_record_t* record);
