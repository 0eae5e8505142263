// Framing: COBS(body) 0x00 with body = msg_id | seq | payload | crc16le (PROTOCOL.md section 1).
#pragma once
#include <stdint.h>

#include "protocol_generated.h"

// Outcome of feeding one byte. The reject names match stiffgrip.protocol.codec REJECT_*.
enum sg_frame_result_t : uint8_t {
    SG_FRAME_NONE = 0,  // byte consumed, no frame finished
    SG_FRAME_OK,
    SG_FRAME_REJECT_EMPTY,
    SG_FRAME_REJECT_OVERSIZE,
    SG_FRAME_REJECT_COBS,
    SG_FRAME_REJECT_SHORT,
    SG_FRAME_REJECT_CRC,
    SG_FRAME_REJECT_UNKNOWN_ID,
    SG_FRAME_REJECT_BAD_LENGTH,
};

const char* sg_frame_result_name(sg_frame_result_t result);

// Payload length bounds of a message id; false for an id the spec does not define.
bool sg_frame_payload_bounds(uint8_t msg_id, uint8_t* min_length, uint8_t* max_length);
bool sg_frame_is_command(uint8_t msg_id);

// Streaming decoder. Memory is one SG_MAX_ENCODED buffer: COBS is decoded in place.
struct sg_frame_decoder_t {
    uint8_t buffer[SG_MAX_ENCODED];
    uint16_t length;      // encoded bytes held (body bytes after a frame completes)
    bool discarding;      // an oversize run is being skipped up to the next delimiter
};

void sg_frame_decoder_init(sg_frame_decoder_t* decoder);
// After SG_FRAME_OK the body is decoder->buffer[0 .. body_length) and stays valid until the next
// call. After a reject, body_length says how much body was recovered (for NACK addressing).
sg_frame_result_t sg_frame_decoder_feed(sg_frame_decoder_t* decoder, uint8_t byte,
                                        uint16_t* body_length);

// The payload of a decoded body (msg_id and seq are body[0] and body[1]).
static inline const uint8_t* sg_frame_payload(const uint8_t* body) { return body + 2; }

// The largest body sg_frame_encode_at takes: COBS of a body below 254 bytes needs no second
// code byte, so a frame is body + CRC + 2 bytes and fits a 256-byte ring with room to spare.
#define SG_FRAME_SMALL_BODY_MAX 251u

// Encodes COBS(body | crc16le) 0x00 into `out` starting at index `at`, where `body` is msg_id,
// seq and payload (body_length <= SG_FRAME_SMALL_BODY_MAX). One pass: the CRC is taken and the
// code bytes back-patched on the way. Indices are uint8_t and wrap modulo 256, so `out` is
// either a 256-byte ring (the TX ring: the frame goes straight into its free slots) or a plain
// buffer with at + body_length + 4 bytes. Returns the index after the delimiter (at + bytes
// written, modulo 256).
uint8_t sg_frame_encode_at(const uint8_t* body, uint8_t body_length, uint8_t* out, uint8_t at);
