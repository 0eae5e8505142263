// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).
// avr-libc calls this polynomial/shift direction "xmodem"; CCITT-FALSE is xmodem started at 0xFFFF.
//
// Byte-wise through a 256-entry table (512 bytes; in flash on AVR): about 14 cycles a byte on
// the ATmega against about 30 for avr-libc's bit-twiddling _crc_xmodem_update plus its call
// overhead, and a FORCE_SAMPLE frame needs 12 of them. The table is built at compile time from
// the bitwise definition below, so the two cannot disagree.
#pragma once
#include <stddef.h>
#include <stdint.h>

#define SG_CRC16_INIT 0xFFFFu

#ifdef __AVR__
#include <avr/pgmspace.h>
#define SG_CRC16_TABLE_ATTR PROGMEM
#define SG_CRC16_TABLE_READ(i) pgm_read_word(&sg_crc16_table[i])
#else
#define SG_CRC16_TABLE_ATTR
#define SG_CRC16_TABLE_READ(i) (sg_crc16_table[i])
#endif

// The reference: one byte, eight shifts.
constexpr uint16_t sg_crc16_update_bitwise(uint16_t crc, uint8_t byte) {
    crc = (uint16_t)(crc ^ ((uint16_t)byte << 8));
    for (uint8_t bit = 0; bit < 8; ++bit) {
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

extern const uint16_t sg_crc16_table[256] SG_CRC16_TABLE_ATTR;

static inline uint16_t sg_crc16_update(uint16_t crc, uint8_t byte) {
    const uint8_t index = (uint8_t)((crc >> 8) ^ byte);
    return (uint16_t)((uint16_t)(crc << 8) ^ SG_CRC16_TABLE_READ(index));
}

uint16_t sg_crc16(const uint8_t* data, size_t length, uint16_t crc = SG_CRC16_INIT);
