// Calibration math: counts to millinewtons (PROTOCOL.md section 3, "Calibration"). The record
// itself is kept in EEPROM by sg_settings.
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
// A direct-mapped memo of counts -> force_mn for the calibration in force. A FlexiForce behind
// its RC filter moves a few counts per millisecond, so at kHz rates most samples repeat a recent
// count, and a hit costs ~30 cycles instead of ~1,000 for the float Horner cubic. The memo only
// replays what sg_calib_force_mn_tared returned, so results stay bit-identical; whoever changes
// the record or tare_conductance must clear it (sg_settings does, whenever it changes them).
#ifndef SG_CALIB_MEMO_SIZE
#define SG_CALIB_MEMO_SIZE 32  // 192 bytes; slot = counts % size, key = the whole count
#endif
static_assert(SG_CALIB_MEMO_SIZE >= 1 && SG_CALIB_MEMO_SIZE <= 256 &&
                  (SG_CALIB_MEMO_SIZE & (SG_CALIB_MEMO_SIZE - 1)) == 0,
              "SG_CALIB_MEMO_SIZE must be a power of two <= 256");
#define SG_CALIB_MEMO_EMPTY 0xFFFFu  // never a 10-bit count

struct sg_calib_memo_t {
    uint16_t counts[SG_CALIB_MEMO_SIZE];  // the key held by each slot; SG_CALIB_MEMO_EMPTY if none
    int32_t force_mn[SG_CALIB_MEMO_SIZE];
};

void sg_calib_memo_clear(sg_calib_memo_t* memo);
// sg_calib_force_mn_tared(record, counts, tare_conductance), remembered per slot.
static inline int32_t sg_calib_memo_force_mn(sg_calib_memo_t* memo,
                                             const sg_calibration_record_t* record,
                                             uint16_t counts, float tare_conductance) {
    // Keys above the ADC range (SG_CALIB_MEMO_EMPTY among them) never come from the ADC and
    // are never remembered, so an empty slot cannot match.
    if (counts > SG_ADC_MAX) return sg_calib_force_mn_tared(record, counts, tare_conductance);
    const uint8_t slot = (uint8_t)(counts & (SG_CALIB_MEMO_SIZE - 1u));
    if (memo->counts[slot] == counts) return memo->force_mn[slot];
    const int32_t force_mn = sg_calib_force_mn_tared(record, counts, tare_conductance);
    memo->counts[slot] = counts;
    memo->force_mn[slot] = force_mn;
    return force_mn;
}

// g(c) = c / (1024 - c) in single precision: proportional to the FlexiForce's conductance in a
// divider with the sensor on the supply side.
float sg_calib_conductance(uint16_t counts);

// Newtons to millinewtons: round half away from zero, clamped to [INT32_MIN + 1, INT32_MAX] so
// a huge negative force can never be mistaken for the invalid marker; NaN is invalid.
int32_t sg_calib_newtons_to_mn(float force_n);

// A record the firmware may put in force: a known, non-`none` model, finite coefficients and a
// tare inside the ADC range.
bool sg_calib_usable(const sg_calibration_record_t* record);
