// Frame encoding for the host harness only: any message the spec allows, up to SG_MAX_PAYLOAD
// (the device itself only ever sends short frames, with sg_frame_encode_at in firmware/core).
#pragma once
#include <stdint.h>

#include <vector>

// Plain COBS in one pass (the code byte is back-patched, no look-ahead), with the `cobs`
// package's edge cases: no trailing code byte after a final 254-byte block. Returns the bytes.
std::vector<uint8_t> sg_cobs_encode(const uint8_t* in, uint16_t length);

// COBS(msg_id | seq | payload | crc16le) 0x00. Bodies that sg_frame_encode_at takes go through
// it, into a 256-byte ring near its end, so the harness checks the device's TX ring path with
// the wrap; longer ones through sg_cobs_encode.
std::vector<uint8_t> sg_frame_encode(uint8_t msg_id, uint8_t seq, const uint8_t* payload,
                                     uint8_t payload_length);
