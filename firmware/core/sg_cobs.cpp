#include "sg_cobs.h"

bool sg_cobs_decode(const uint8_t* in, uint16_t length, uint8_t* out, uint16_t* out_length) {
    uint16_t i = 0;
    uint16_t n = 0;
    while (i < length) {
        const uint8_t code = in[i];
        if (code == 0 || (uint16_t)(i + code) > length) return false;
        ++i;
        for (uint8_t k = 1; k < code; ++k) {
            if (in[i] == 0) return false;
            out[n++] = in[i++];
        }
        if (code != 0xFFu && i < length) out[n++] = 0;
    }
    *out_length = n;
    return true;
}
