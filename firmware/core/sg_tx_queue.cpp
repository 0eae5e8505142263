#include "sg_tx_queue.h"

#include <string.h>

#include "sg_device.h"

namespace {

// The longest device-to-host payload; a frame is built in a body this size on the stack.
constexpr uint8_t kMaxTxPayload = SG_STATUS_SIZE;
static_assert(SG_HELLO_SIZE <= kMaxTxPayload && SG_FORCE_SAMPLE_SIZE <= kMaxTxPayload &&
                  SG_ACK_SIZE <= kMaxTxPayload && SG_NACK_SIZE <= kMaxTxPayload &&
                  SG_CALIBRATION_SIZE <= kMaxTxPayload,
              "a device-to-host payload is longer than the transmit buffers");
constexpr uint8_t kMaxTxBody = kMaxTxPayload + 2u;  // msg_id, seq, payload (the CRC goes on the wire)
static_assert(kMaxTxBody <= SG_FRAME_SMALL_BODY_MAX, "device frames take sg_frame_encode_at");
constexpr uint8_t kMaxTxWire = kMaxTxBody + 4u;  // CRC, one COBS code byte, one delimiter

uint8_t build_payload(const sg_device_t* d, const sg_control_entry_t* e, uint8_t* out) {
    switch (e->msg_id) {
        case SG_MSG_ACK: {
            const sg_ack_t m = {e->command, e->command_seq, e->value};
            return sg_ack_encode(&m, out);
        }
        case SG_MSG_NACK: {
            const sg_nack_t m = {e->command, e->command_seq, (uint8_t)e->value};
            return sg_nack_encode(&m, out);
        }
        case SG_MSG_HELLO: {
            sg_hello_t m;
            m.protocol_version = SG_PROTOCOL_VERSION;
            m.schema_hash = SG_SCHEMA_HASH;
            m.firmware_major = SG_FIRMWARE_MAJOR;
            m.firmware_minor = SG_FIRMWARE_MINOR;
            m.firmware_patch = SG_FIRMWARE_PATCH;
            m.board = d->board;
            m.sample_rate_hz = d->rate_hz;
            m.baud = SG_BAUD;
            m.streaming = d->streaming ? 1 : 0;
            m.calibration_valid = d->calibration_valid ? 1 : 0;
            m.calibration_crc = d->calibration_valid ? d->calibration_crc : 0;
            m.reset_cause = d->reset_cause;
            return sg_hello_encode(&m, out);
        }
        case SG_MSG_STATUS: {
            sg_status_t m;
            m.uptime_ms = d->hw->millis(d->hw->context);
            m.samples_taken = d->counters.samples_taken;
            m.samples_dropped_tx = d->counters.samples_dropped_tx;
            m.sample_overruns = d->counters.sample_overruns;
            m.rx_frames_ok = d->counters.rx_frames_ok;
            m.rx_frames_rejected = d->counters.rx_frames_rejected;
            m.rx_overflows = d->counters.rx_overflows;
            m.adc_saturations = d->counters.adc_saturations;
            m.control_overflows = d->counters.control_overflows;
            m.sample_rate_hz = d->rate_hz;
            m.streaming = d->streaming ? 1 : 0;
            m.calibration_valid = d->calibration_valid ? 1 : 0;
            return sg_status_encode(&m, out);
        }
        case SG_MSG_CALIBRATION: {
            sg_calibration_t m;
            memset(&m, 0, sizeof m);
            if (d->calibration_valid) {
                const sg_calibration_record_t* r = &d->calibration;
                m.valid = 1;
                m.crc = d->calibration_crc;
                m.model = r->model;
                m.tare_counts = r->tare_counts;
                m.c0 = r->c0;
                m.c1 = r->c1;
                m.c2 = r->c2;
                m.c3 = r->c3;
                m.sensor_id = r->sensor_id;
                m.created_unix = r->created_unix;
            }
            return sg_calibration_encode(&m, out);
        }
        default:
            return 0;
    }
}

// Kept out of line: its frame (a 42-byte body, 18 saved registers) cost ~110 cycles per poll
// pass even with the queue empty, when it was inlined or called unconditionally.
__attribute__((noinline)) bool flush_control_queue(sg_device_t* d) {
    bool sent = false;
    uint8_t body[kMaxTxBody];
    while (d->control_count > 0) {
        const sg_control_entry_t* e = &d->control[d->control_head];
        body[0] = e->msg_id;
        const uint8_t length = build_payload(d, e, body + 2);
        if (!sg_tx_send_body(d, body, length)) break;
        d->control_head = (uint8_t)((d->control_head + 1u) % SG_CONTROL_QUEUE_LENGTH);
        --d->control_count;
        sent = true;
    }
    return sent;
}

}  // namespace

// seq is taken when a frame reaches the transmit buffer, so frames dropped before that
// (samples_dropped_tx, control_overflows) leave no seq gap: a gap means loss on the wire.
bool sg_tx_send_body(sg_device_t* d, uint8_t* body, uint8_t length) {
    const uint8_t body_length = (uint8_t)(length + 2u);
    // Below 254 body bytes COBS adds one code byte; then the CRC and the delimiter.
    const uint8_t wire_size = (uint8_t)(body_length + 4u);
    sg_tx_ring_t* ring = d->tx_ring;
    if (ring != nullptr) {
        if (ring->free_slots() < wire_size) return false;
        body[1] = d->tx_seq;
        // The free slots start at head; the consumer (the UDRE interrupt) reads none of them
        // until publish, so the frame is written in place and handed over in one step.
        const uint8_t head = sg_frame_encode_at(body, body_length, ring->items, ring->head);
        ring->publish(head);
        d->tx_kick(d->hw->context);
    } else {
        const sg_device_hw_t* hw = d->hw;
        if (hw->tx_free(hw->context) < wire_size) return false;
        body[1] = d->tx_seq;
        uint8_t wire[kMaxTxWire];
        const uint8_t n = sg_frame_encode_at(body, body_length, wire, 0);
        for (uint8_t i = 0; i < n; ++i) hw->tx_put(hw->context, wire[i]);
    }
    d->tx_seq = (uint8_t)(d->tx_seq + 1u);
    return true;
}

void sg_tx_enqueue(sg_device_t* d, uint8_t msg_id, uint8_t command, uint8_t command_seq,
                   uint32_t value) {
    if (d->control_count >= SG_CONTROL_QUEUE_LENGTH) {
        ++d->counters.control_overflows;
        return;
    }
    const uint8_t slot = (uint8_t)((d->control_head + d->control_count) % SG_CONTROL_QUEUE_LENGTH);
    sg_control_entry_t* e = &d->control[slot];
    e->msg_id = msg_id;
    e->command = command;
    e->command_seq = command_seq;
    e->value = value;
    ++d->control_count;
}

bool sg_tx_flush_control(sg_device_t* d) { return d->control_count != 0 && flush_control_queue(d); }
