#include "sg_crc.h"

namespace {
struct crc_table {
    uint16_t entry[256];
};
constexpr crc_table make_table() {
    crc_table t{};
    for (uint16_t i = 0; i < 256; ++i) t.entry[i] = sg_crc16_update_bitwise(0, (uint8_t)i);
    return t;
}
constexpr crc_table kTable = make_table();
static_assert(kTable.entry[1] == 0x1021u && kTable.entry[255] == 0x1EF0u, "CRC table");
}  // namespace

// Entry i is the CRC register after shifting byte i through a zero register, i.e.
// update(0, i); then update(crc, b) = (crc << 8) ^ table[(crc >> 8) ^ b].
#define SG_T(i) kTable.entry[i]
#define SG_T8(i) SG_T(i), SG_T(i + 1), SG_T(i + 2), SG_T(i + 3), SG_T(i + 4), SG_T(i + 5), SG_T(i + 6), SG_T(i + 7)
#define SG_T64(i) SG_T8(i), SG_T8(i + 8), SG_T8(i + 16), SG_T8(i + 24), SG_T8(i + 32), SG_T8(i + 40), SG_T8(i + 48), SG_T8(i + 56)
const uint16_t sg_crc16_table[256] SG_CRC16_TABLE_ATTR = {SG_T64(0), SG_T64(64), SG_T64(128), SG_T64(192)};
#undef SG_T64
#undef SG_T8
#undef SG_T

uint16_t sg_crc16(const uint8_t* data, size_t length, uint16_t crc) {
    for (size_t i = 0; i < length; ++i) crc = sg_crc16_update(crc, data[i]);
    return crc;
}
