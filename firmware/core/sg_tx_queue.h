// The transmit side, as grbl's serial and report files split it: every frame the board sends
// goes into the UART's TX ring here, in seq order; control frames (ACK, NACK, HELLO, STATUS,
// CALIBRATION) wait in a bounded queue ahead of the samples, and their payloads are built only
// when they are written.
#pragma once
#include <stdint.h>

#include "protocol_generated.h"
#include "sg_ring.h"

struct sg_device_t;

// The glue's TX ring (the spec's tx_ring_bytes). A frame is encoded straight into the free slots
// after `head` (sg_frame_encode_at), published with one head update, and `kick` tells the glue
// there is output (the AVR glue switches the UDRE interrupt on). Without it, frames go out byte
// by byte through hw->tx_put.
typedef sg_ring<uint8_t, SG_TX_RING_BYTES> sg_tx_ring_t;
static_assert(SG_TX_RING_BYTES == 256, "frames are encoded into the TX ring with wrapping uint8_t indices");
typedef void (*sg_tx_kick_fn)(void* context);

// A queued control frame. HELLO, STATUS and CALIBRATION payloads are built when the frame is
// written, which keeps an entry at 7 bytes instead of 42 (a STATUS payload is 40).
struct sg_control_entry_t {
    uint8_t msg_id;
    uint8_t command;
    uint8_t command_seq;
    uint32_t value;  // ACK value, or NACK result code
};

// `body` holds msg_id at [0] and `length` payload bytes at [2..]; the seq goes into [1] here.
// False, and nothing sent, when the frame does not fit the transmit buffer now.
bool sg_tx_send_body(sg_device_t* device, uint8_t* body, uint8_t length);

// Queues a control frame; a full queue counts a control overflow.
void sg_tx_enqueue(sg_device_t* device, uint8_t msg_id, uint8_t command, uint8_t command_seq,
                   uint32_t value);
static inline void sg_tx_ack(sg_device_t* device, uint8_t command, uint8_t seq, uint32_t value) {
    sg_tx_enqueue(device, SG_MSG_ACK, command, seq, value);
}
static inline void sg_tx_nack(sg_device_t* device, uint8_t command, uint8_t seq, uint8_t result) {
    sg_tx_enqueue(device, SG_MSG_NACK, command, seq, result);
}

// Sends queued control frames, first in first out, while they fit; true when any went.
bool sg_tx_flush_control(sg_device_t* device);
