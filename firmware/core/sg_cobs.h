// Consistent Overhead Byte Stuffing, written by hand: the host uses the PyPI `cobs` package, but
// nothing comparable runs on an ATmega328P, and we need exactly that package's edge cases
// (no trailing code byte after a final 254-byte block, code 0xFF adds no zero).
#pragma once
#include <stdint.h>

// Byte sink: frames are written byte by byte straight into a transmit ring, never staged.
struct sg_sink_t {
    void (*put)(void* context, uint8_t byte);
    void* context;
};

// Reads byte i of a virtual input, so a frame body (id, seq, payload, crc) is encoded without
// being copied into one buffer first.
typedef uint8_t (*sg_cobs_source_fn)(const void* context, uint16_t index);

// Encodes `length` bytes from `source` into `sink` (no delimiter); returns the bytes written.
uint16_t sg_cobs_encode_source(sg_cobs_source_fn source, const void* context, uint16_t length,
                               const sg_sink_t* sink);
// Encodes a plain buffer; `out` needs sg_cobs_max_encoded(length) bytes.
uint16_t sg_cobs_encode(const uint8_t* in, uint16_t length, uint8_t* out);
// Decodes in place or into `out` (out may equal in: output never overtakes input).
// Returns false when a code byte points past the end (the `cobs` reject reason).
bool sg_cobs_decode(const uint8_t* in, uint16_t length, uint8_t* out, uint16_t* out_length);

static inline uint16_t sg_cobs_max_encoded(uint16_t length) {
    return (uint16_t)(length + length / 254u + 1u);
}
