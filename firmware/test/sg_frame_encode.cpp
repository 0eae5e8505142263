#include "sg_frame_encode.h"

#include "sg_crc.h"
#include "sg_frame.h"

std::vector<uint8_t> sg_cobs_encode(const uint8_t* in, uint16_t length) {
    std::vector<uint8_t> out(1);
    size_t code_at = 0;  // where the current block's code byte goes, once it is known
    uint8_t code = 1;
    for (uint16_t i = 0; i < length; ++i) {
        const uint8_t byte = in[i];
        if (byte == 0) {
            out[code_at] = code;
            code_at = out.size();
            out.push_back(0);
            code = 1;
            continue;
        }
        out.push_back(byte);
        if (++code == 0xFFu) {
            out[code_at] = code;
            if ((uint16_t)(i + 1u) == length) return out;  // a final full block: no closing code
            code_at = out.size();
            out.push_back(0);
            code = 1;
        }
    }
    out[code_at] = code;
    return out;
}

std::vector<uint8_t> sg_frame_encode(uint8_t msg_id, uint8_t seq, const uint8_t* payload,
                                     uint8_t payload_length) {
    uint8_t body[SG_MAX_BODY];
    body[0] = msg_id;
    body[1] = seq;
    for (uint8_t i = 0; i < payload_length; ++i) body[2u + i] = payload[i];
    const uint16_t length = (uint16_t)(payload_length + 2u);
    if (length <= SG_FRAME_SMALL_BODY_MAX) {
        uint8_t ring[256];
        const uint8_t start = 250u;
        const uint8_t end = sg_frame_encode_at(body, (uint8_t)length, ring, start);
        std::vector<uint8_t> wire;
        for (uint8_t i = start; i != end; ++i) wire.push_back(ring[i]);
        return wire;
    }
    sg_put_u16(body + length, sg_crc16(body, length));
    std::vector<uint8_t> wire = sg_cobs_encode(body, (uint16_t)(length + 2u));
    wire.push_back(0);
    return wire;
}
