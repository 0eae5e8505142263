// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).
// avr-libc calls this polynomial/shift direction "xmodem"; CCITT-FALSE is xmodem started at 0xFFFF.
#pragma once
#include <stddef.h>
#include <stdint.h>

#define SG_CRC16_INIT 0xFFFFu

#ifdef __AVR__
#include <util/crc16.h>
static inline uint16_t sg_crc16_update(uint16_t crc, uint8_t byte) {
    return _crc_xmodem_update(crc, byte);
}
#else
static inline uint16_t sg_crc16_update(uint16_t crc, uint8_t byte) {
    crc = (uint16_t)(crc ^ ((uint16_t)byte << 8));
    for (uint8_t bit = 0; bit < 8; ++bit) {
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}
#endif

uint16_t sg_crc16(const uint8_t* data, size_t length, uint16_t crc = SG_CRC16_INIT);
