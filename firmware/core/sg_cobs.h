// Consistent Overhead Byte Stuffing, written by hand: the host uses the PyPI `cobs` package, but
// nothing comparable runs on an ATmega328P, and we need exactly that package's edge cases
// (no trailing code byte after a final 254-byte block, code 0xFF adds no zero).
#pragma once
#include <stdint.h>

// Byte sink, for callers that want bytes one at a time (the host harness). The device itself
// encodes a frame into a small buffer and hands it to the transmit ring in one block.
struct sg_sink_t {
    void (*put)(void* context, uint8_t byte);
    void* context;
};

// Encodes a plain buffer in one pass (the code byte is back-patched, no look-ahead); `out`
// needs sg_cobs_max_encoded(length) bytes and must not overlap `in`. Returns the bytes written.
uint16_t sg_cobs_encode(const uint8_t* in, uint16_t length, uint8_t* out);
// Decodes in place or into `out` (out may equal in: output never overtakes input).
// Returns false when a code byte points past the end (the `cobs` reject reason).
bool sg_cobs_decode(const uint8_t* in, uint16_t length, uint8_t* out, uint16_t* out_length);

static inline uint16_t sg_cobs_max_encoded(uint16_t length) {
    return (uint16_t)(length + length / 254u + 1u);
}
