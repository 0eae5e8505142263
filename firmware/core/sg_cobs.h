// Consistent Overhead Byte Stuffing, decoding, written by hand: the host uses the PyPI `cobs`
// package, but nothing comparable runs on an ATmega328P, and we need exactly that package's edge
// cases (a block with code 0xFF adds no zero). The device's encoder is sg_frame_encode_at.
#pragma once
#include <stdint.h>

// Decodes in place or into `out` (out may equal in: output never overtakes input).
// Returns false when a code byte points past the end (the `cobs` reject reason).
bool sg_cobs_decode(const uint8_t* in, uint16_t length, uint8_t* out, uint16_t* out_length);
