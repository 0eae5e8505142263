#include "sg_cobs.h"

uint16_t sg_cobs_encode(const uint8_t* in, uint16_t length, uint8_t* out) {
    uint16_t code_at = 0;  // where the current block's code byte goes, once it is known
    uint16_t n = 1;
    uint8_t code = 1;
    for (uint16_t i = 0; i < length; ++i) {
        const uint8_t byte = in[i];
        if (byte == 0) {
            out[code_at] = code;
            code_at = n++;
            code = 1;
            continue;
        }
        out[n++] = byte;
        if (++code == 0xFFu) {
            out[code_at] = code;
            if ((uint16_t)(i + 1u) == length) return n;  // a final full block: no closing code
            code_at = n++;
            code = 1;
        }
    }
    out[code_at] = code;
    return n;
}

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
