#include "sg_crc.h"

uint16_t sg_crc16(const uint8_t* data, size_t length, uint16_t crc) {
    for (size_t i = 0; i < length; ++i) crc = sg_crc16_update(crc, data[i]);
    return crc;
}
