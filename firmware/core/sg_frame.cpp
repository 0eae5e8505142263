#include "sg_frame.h"

#include "sg_cobs.h"
#include "sg_config.h"
#include "sg_crc.h"

const char* sg_frame_result_name(sg_frame_result_t result) {
    switch (result) {
        case SG_FRAME_NONE: return "none";
        case SG_FRAME_OK: return "ok";
        case SG_FRAME_REJECT_EMPTY: return "empty";
        case SG_FRAME_REJECT_OVERSIZE: return "oversize";
        case SG_FRAME_REJECT_COBS: return "cobs";
        case SG_FRAME_REJECT_SHORT: return "short";
        case SG_FRAME_REJECT_CRC: return "crc";
        case SG_FRAME_REJECT_UNKNOWN_ID: return "unknown_id";
        case SG_FRAME_REJECT_BAD_LENGTH: return "bad_length";
    }
    return "?";
}

// Built from the generated sizes; the generator does not emit an id table. The hypothesis
// differential test draws every message from the spec, so a message added there but missing
// here fails the build's tests instead of silently answering unknown_id.
#define SG_BOUNDS(name)              \
    case SG_MSG_##name:              \
        *min_length = SG_##name##_SIZE; \
        *max_length = SG_##name##_MAX_SIZE; \
        return true

bool sg_frame_payload_bounds(uint8_t msg_id, uint8_t* min_length, uint8_t* max_length) {
    switch (msg_id) {
        SG_BOUNDS(HELLO);
        SG_BOUNDS(FORCE_SAMPLE);
        SG_BOUNDS(STATUS);
        SG_BOUNDS(ACK);
        SG_BOUNDS(NACK);
        SG_BOUNDS(CALIBRATION);
        SG_BOUNDS(HELLO_REQUEST);
        SG_BOUNDS(PING);
        SG_BOUNDS(START_STREAM);
        SG_BOUNDS(STOP_STREAM);
        SG_BOUNDS(SET_RATE);
        SG_BOUNDS(TARE);
        SG_BOUNDS(GET_CALIBRATION);
        SG_BOUNDS(SET_CALIBRATION);
        SG_BOUNDS(RESET_COUNTERS);
        SG_BOUNDS(CLEAR_CALIBRATION);
        default: return false;
    }
}
#undef SG_BOUNDS

bool sg_frame_is_command(uint8_t msg_id) {
    // Every host_to_device id in the spec lives at 0x10 and above; device_to_host below.
    uint8_t lo, hi;
    return msg_id >= SG_MSG_HELLO_REQUEST && sg_frame_payload_bounds(msg_id, &lo, &hi);
}

void sg_frame_decoder_init(sg_frame_decoder_t* decoder) {
    decoder->length = 0;
    decoder->discarding = false;
}

static sg_frame_result_t check_body(const uint8_t* body, uint16_t length) {
    // Same order as Codec.decode_body, so C++ and Python agree on the reason, not just on "bad".
    if (length < 4) return SG_FRAME_REJECT_SHORT;
    if (length > SG_MAX_BODY) return SG_FRAME_REJECT_OVERSIZE;
    const uint16_t received = sg_get_u16(body + length - 2);
    if (sg_crc16(body, (uint16_t)(length - 2)) != received) return SG_FRAME_REJECT_CRC;
    uint8_t min_length, max_length;
    if (!sg_frame_payload_bounds(body[0], &min_length, &max_length)) return SG_FRAME_REJECT_UNKNOWN_ID;
    const uint16_t payload_length = (uint16_t)(length - 4);
    if (payload_length < min_length || payload_length > max_length) return SG_FRAME_REJECT_BAD_LENGTH;
    return SG_FRAME_OK;
}

sg_frame_result_t sg_frame_decoder_feed(sg_frame_decoder_t* decoder, uint8_t byte,
                                        uint16_t* body_length) {
    *body_length = 0;
    if (byte != 0) {
        if (decoder->discarding) return SG_FRAME_NONE;
        if (decoder->length >= SG_MAX_ENCODED) {
            decoder->discarding = true;
            return SG_FRAME_NONE;
        }
        decoder->buffer[decoder->length++] = byte;
        return SG_FRAME_NONE;
    }
    const uint16_t encoded_length = decoder->length;
    const bool oversize = decoder->discarding;
    decoder->length = 0;
    decoder->discarding = false;
    if (oversize) return SG_FRAME_REJECT_OVERSIZE;
    if (encoded_length == 0) return SG_FRAME_REJECT_EMPTY;
    uint16_t length = 0;
    if (!sg_cobs_decode(decoder->buffer, encoded_length, decoder->buffer, &length)) {
        return SG_FRAME_REJECT_COBS;
    }
    *body_length = length;
    return check_body(decoder->buffer, length);
}

namespace {

// COBS on the fly: a zero closes the current block, whose code byte was held back until now; any
// other byte is copied. The uint8_t indices wrap modulo 256 by design (see the header).
struct cobs_writer_t {
    uint8_t* out;
    uint8_t code_at;  // where the current block's code byte goes, once it is known
    uint8_t next;
    uint8_t code;

    SG_ALWAYS_INLINE void put(uint8_t byte) {
        if (byte == 0) {
            out[code_at] = code;
            code_at = next++;
            code = 1;
        } else {
            out[next++] = byte;
            ++code;
        }
    }
};

}  // namespace

uint8_t sg_frame_encode_at(const uint8_t* body, uint8_t body_length, uint8_t* out, uint8_t at) {
    // Below 254 body bytes no block reaches 254 bytes, so no code byte is 0xFF and 8-bit
    // counts do.
    cobs_writer_t writer = {out, at, (uint8_t)(at + 1u), 1};
    uint16_t crc = SG_CRC16_INIT;
    for (uint8_t n = body_length; n > 0; --n) {
        const uint8_t byte = *body++;
        crc = sg_crc16_update(crc, byte);
        writer.put(byte);
    }
    writer.put((uint8_t)crc);  // the CRC, little-endian
    writer.put((uint8_t)(crc >> 8));
    out[writer.code_at] = writer.code;
    out[writer.next++] = 0;
    return writer.next;
}
