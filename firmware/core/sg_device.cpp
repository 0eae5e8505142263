#include "sg_device.h"

#include <string.h>

namespace {

const sg_settings_record_t kDefaultSettings = {SG_BOOT_RATE_HZ, 1};

// ------------------------------------------------------------------ transmit
// The longest device-to-host payload; a frame is built in a body this size on the stack.
constexpr uint8_t kMaxTxPayload = SG_STATUS_SIZE;
static_assert(SG_HELLO_SIZE <= kMaxTxPayload && SG_FORCE_SAMPLE_SIZE <= kMaxTxPayload &&
                  SG_ACK_SIZE <= kMaxTxPayload && SG_NACK_SIZE <= kMaxTxPayload &&
                  SG_CALIBRATION_SIZE <= kMaxTxPayload,
              "a device-to-host payload is longer than the transmit buffers");
constexpr uint8_t kMaxTxBody = kMaxTxPayload + 2u;  // msg_id, seq, payload (the CRC goes on the wire)
static_assert(kMaxTxBody <= SG_FRAME_SMALL_BODY_MAX, "device frames take sg_frame_encode_at");
constexpr uint8_t kMaxTxWire = kMaxTxBody + 4u;  // CRC, one COBS code byte, one delimiter

// `body` holds msg_id at [0] and `length` payload bytes at [2..]; the seq goes into [1] here.
// seq is taken when a frame reaches the transmit buffer, so frames dropped before that
// (samples_dropped_tx, control_overflows) leave no seq gap: a gap means loss on the wire.
bool send_body(sg_device_t* d, uint8_t* body, uint8_t length) {
    const uint8_t body_length = (uint8_t)(length + 2u);
    const uint8_t wire_size = (uint8_t)(body_length + 4u);  // sg_frame_wire_size(length)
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

void enqueue(sg_device_t* d, uint8_t msg_id, uint8_t command, uint8_t command_seq, uint32_t value) {
    if (d->control_count >= SG_CONTROL_QUEUE_SIZE) {
        ++d->counters.control_overflows;
        return;
    }
    const uint8_t slot = (uint8_t)((d->control_head + d->control_count) % SG_CONTROL_QUEUE_SIZE);
    sg_control_entry_t* e = &d->control[slot];
    e->msg_id = msg_id;
    e->command = command;
    e->command_seq = command_seq;
    e->value = value;
    ++d->control_count;
}

void ack(sg_device_t* d, uint8_t command, uint8_t seq, uint32_t value) {
    enqueue(d, SG_MSG_ACK, command, seq, value);
}
void nack(sg_device_t* d, uint8_t command, uint8_t seq, uint8_t result) {
    enqueue(d, SG_MSG_NACK, command, seq, result);
}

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

// Control frames go out first and in order; a frame that does not fit waits for the UART.
// Kept out of line: its frame (a 42-byte body, 18 saved registers) cost ~110 cycles per poll
// pass even with the queue empty, when it was inlined or called unconditionally.
__attribute__((noinline)) bool flush_control_queue(sg_device_t* d) {
    bool sent = false;
    uint8_t body[kMaxTxBody];
    while (d->control_count > 0) {
        const sg_control_entry_t* e = &d->control[d->control_head];
        body[0] = e->msg_id;
        const uint8_t length = build_payload(d, e, body + 2);
        if (!send_body(d, body, length)) break;
        d->control_head = (uint8_t)((d->control_head + 1u) % SG_CONTROL_QUEUE_SIZE);
        --d->control_count;
        sent = true;
    }
    return sent;
}
bool flush_control(sg_device_t* d) { return d->control_count != 0 && flush_control_queue(d); }

// ------------------------------------------------------------------ calibration state
void set_calibration(sg_device_t* d, const sg_calibration_record_t* record, uint16_t crc) {
    d->calibration = *record;
    d->calibration_crc = crc;
    d->calibration_valid = true;
    d->tare_conductance = sg_calib_conductance(record->tare_counts);
    sg_calib_memo_clear(&d->memo);  // its forces belong to the old record or tare
}

void invalidate_calibration(sg_device_t* d) {
    memset(&d->calibration, 0, sizeof d->calibration);
    d->calibration_valid = false;
    d->calibration_crc = 0;
    sg_calib_memo_clear(&d->memo);
}

// ------------------------------------------------------------------ EEPROM jobs
bool job_running(const sg_device_t* d) { return d->job.kind != SG_JOB_NONE; }

void start_job(sg_device_t* d, sg_eeprom_job_kind_t kind, uint16_t address, uint8_t length,
               uint8_t command, uint8_t command_seq, uint32_t ack_value) {
    d->job.kind = kind;
    d->job.address = address;
    d->job.length = length;
    d->job.index = 0;
    d->job.command = command;
    d->job.command_seq = command_seq;
    d->job.ack_value = ack_value;
}

void finish_job(sg_device_t* d, bool verified) {
    sg_eeprom_job_t* job = &d->job;
    if (!verified) {
        nack(d, job->command, job->command_seq, SG_RESULT_EEPROM_VERIFY_FAILED);
    } else {
        switch (job->kind) {
            case SG_JOB_SET_CALIBRATION:
            case SG_JOB_TARE:
                set_calibration(d, &d->job_record, (uint16_t)job->ack_value);
                if (job->kind == SG_JOB_TARE) job->ack_value = d->calibration.tare_counts;
                break;
            default:
                break;
        }
        ack(d, job->command, job->command_seq, job->ack_value);
    }
    job->kind = SG_JOB_NONE;
}

// At most one byte write is started per pass; unchanged bytes are skipped (EEPROM wear, time).
bool step_job(sg_device_t* d) {
    sg_eeprom_job_t* job = &d->job;
    if (job->kind == SG_JOB_NONE) return false;
    const sg_device_hw_t* hw = d->hw;
    if (!hw->eeprom_ready(hw->context)) return false;
    while (job->index < job->length) {
        const uint16_t address = (uint16_t)(job->address + job->index);
        const uint8_t wanted = job->image[job->index];
        ++job->index;
        if (hw->eeprom_read(hw->context, address) != wanted) {
            hw->eeprom_write(hw->context, address, wanted);
            return true;
        }
    }
    // Every write has completed (eeprom_ready): read the whole record back before trusting it.
    bool same = true;
    for (uint8_t i = 0; i < job->length; ++i) {
        if (hw->eeprom_read(hw->context, (uint16_t)(job->address + i)) != job->image[i]) same = false;
    }
    finish_job(d, same);
    return true;
}

void write_settings(sg_device_t* d, uint8_t command, uint8_t seq, uint32_t ack_value) {
    sg_settings_record_image(&d->boot_settings, d->job.image);
    start_job(d, SG_JOB_SETTINGS, SG_SETTINGS_RECORD_ADDRESS, SG_SETTINGS_RECORD_SIZE, command, seq,
              ack_value);
}

void write_calibration(sg_device_t* d, sg_eeprom_job_kind_t kind, uint8_t command, uint8_t seq) {
    const uint16_t crc = sg_calib_record_image(&d->job_record, d->job.image);
    start_job(d, kind, SG_CALIBRATION_RECORD_ADDRESS, SG_CALIBRATION_RECORD_SIZE, command, seq, crc);
}

// ------------------------------------------------------------------ sampler
void apply_rate(sg_device_t* d, uint16_t rate_hz) {
    sg_sampler_config_t config;
    sg_sampler_configure(rate_hz, &config);
    d->rate_hz = rate_hz;
    d->period_cycles = config.period_cycles;
    d->hw->set_rate(d->hw->context, &config);
}

bool rate_allowed(uint16_t rate_hz) { return rate_hz >= SG_MIN_RATE_HZ && rate_hz <= SG_MAX_RATE_HZ; }

// ------------------------------------------------------------------ commands
void handle_command(sg_device_t* d, uint8_t id, uint8_t seq, const uint8_t* payload, uint8_t length) {
    switch (id) {
        case SG_MSG_HELLO_REQUEST:
            ack(d, id, seq, 0);
            enqueue(d, SG_MSG_HELLO, 0, 0, 0);
            return;
        case SG_MSG_PING:
            ack(d, id, seq, length);
            return;
        case SG_MSG_START_STREAM:
        case SG_MSG_STOP_STREAM: {
            const uint8_t persist = payload[0];
            if (persist > 1) return nack(d, id, seq, SG_RESULT_OUT_OF_RANGE);
            if (persist && (job_running(d) || d->tare.active)) return nack(d, id, seq, SG_RESULT_BUSY);
            const bool start = id == SG_MSG_START_STREAM;
            d->streaming = start;
            const uint32_t value = start ? d->rate_hz : 0;
            if (!persist) return ack(d, id, seq, value);
            d->boot_settings.stream_at_boot = start ? 1 : 0;
            return write_settings(d, id, seq, value);
        }
        case SG_MSG_SET_RATE: {
            sg_set_rate_t m;
            sg_set_rate_decode(payload, length, &m);
            if (!rate_allowed(m.rate_hz) || m.persist > 1) return nack(d, id, seq, SG_RESULT_OUT_OF_RANGE);
            if (m.persist && (job_running(d) || d->tare.active)) return nack(d, id, seq, SG_RESULT_BUSY);
            apply_rate(d, m.rate_hz);
            const uint32_t millihertz = sg_sampler_millihertz(d->period_cycles);
            if (!m.persist) return ack(d, id, seq, millihertz);
            d->boot_settings.rate_hz = m.rate_hz;
            return write_settings(d, id, seq, millihertz);
        }
        case SG_MSG_TARE: {
            if (!d->calibration_valid) return nack(d, id, seq, SG_RESULT_NOT_CALIBRATED);
            if (d->tare.active || job_running(d)) return nack(d, id, seq, SG_RESULT_BUSY);
            d->tare.active = true;
            d->tare.target = payload[0] ? payload[0] : (uint8_t)SG_TARE_DEFAULT_SAMPLES;
            d->tare.taken = 0;
            d->tare.sum = 0;
            d->tare.command_seq = seq;
            return;
        }
        case SG_MSG_GET_CALIBRATION:
            ack(d, id, seq, d->calibration_valid ? d->calibration_crc : 0);
            enqueue(d, SG_MSG_CALIBRATION, 0, 0, 0);
            return;
        case SG_MSG_SET_CALIBRATION: {
            sg_set_calibration_t m;
            sg_set_calibration_decode(payload, length, &m);
            sg_calibration_record_t r;
            r.model = m.model;
            r.tare_counts = m.tare_counts;
            r.c0 = m.c0;
            r.c1 = m.c1;
            r.c2 = m.c2;
            r.c3 = m.c3;
            r.sensor_id = m.sensor_id;
            r.created_unix = m.created_unix;
            if (!sg_calib_usable(&r)) return nack(d, id, seq, SG_RESULT_INVALID_CALIBRATION);
            if (d->tare.active || job_running(d)) return nack(d, id, seq, SG_RESULT_BUSY);
            d->job_record = r;
            return write_calibration(d, SG_JOB_SET_CALIBRATION, id, seq);
        }
        case SG_MSG_RESET_COUNTERS:
            memset(&d->counters, 0, sizeof d->counters);
            return ack(d, id, seq, 0);
        case SG_MSG_CLEAR_CALIBRATION:
            if (d->tare.active || job_running(d)) return nack(d, id, seq, SG_RESULT_BUSY);
            // Stop using the old record at once: if the erase fails half-way, the EEPROM copy
            // fails its CRC at the next boot anyway.
            invalidate_calibration(d);
            memset(d->job.image, 0xFF, SG_CALIBRATION_RECORD_SIZE);
            start_job(d, SG_JOB_CLEAR_CALIBRATION, SG_CALIBRATION_RECORD_ADDRESS,
                      SG_CALIBRATION_RECORD_SIZE, id, seq, 0);
            return;
        default:
            return nack(d, id, seq, SG_RESULT_UNKNOWN_MESSAGE);
    }
}

void handle_byte(sg_device_t* d, uint8_t byte) {
    uint16_t length = 0;
    const sg_frame_result_t result = sg_frame_decoder_feed(&d->decoder, byte, &length);
    if (result == SG_FRAME_NONE) return;
    const uint8_t* body = d->decoder.buffer;
    const uint8_t id = length >= 1 ? body[0] : 0;
    const uint8_t seq = length >= 2 ? body[1] : 0;
    switch (result) {
        case SG_FRAME_OK:
            if (!sg_frame_is_command(id)) {
                ++d->counters.rx_frames_rejected;
                return nack(d, id, seq, SG_RESULT_NOT_A_COMMAND);
            }
            ++d->counters.rx_frames_ok;
            return handle_command(d, id, seq, sg_frame_payload(body), (uint8_t)(length - 4u));
        case SG_FRAME_REJECT_EMPTY:
        case SG_FRAME_REJECT_OVERSIZE:
        case SG_FRAME_REJECT_COBS:
            ++d->counters.rx_frames_rejected;
            return nack(d, 0, 0, SG_RESULT_FRAME_ERROR);
        case SG_FRAME_REJECT_SHORT:
        case SG_FRAME_REJECT_CRC:
            ++d->counters.rx_frames_rejected;
            return nack(d, id, seq, SG_RESULT_BAD_CRC);
        case SG_FRAME_REJECT_UNKNOWN_ID:
            ++d->counters.rx_frames_rejected;
            return nack(d, id, seq, SG_RESULT_UNKNOWN_MESSAGE);
        case SG_FRAME_REJECT_BAD_LENGTH:
            ++d->counters.rx_frames_rejected;
            // A device-to-host id is refused as such whatever its length: that is the real fault.
            return nack(d, id, seq,
                        sg_frame_is_command(id) ? SG_RESULT_BAD_LENGTH : SG_RESULT_NOT_A_COMMAND);
        case SG_FRAME_NONE:
            return;
    }
}

// ------------------------------------------------------------------ samples
void tare_sample(sg_device_t* d, uint16_t counts) {
    sg_tare_state_t* t = &d->tare;
    t->sum += counts;
    if (++t->taken < t->target) return;
    t->active = false;
    const uint16_t mean = (uint16_t)((t->sum + t->target / 2u) / t->target);
    d->job_record = d->calibration;
    d->job_record.tare_counts = mean;
    write_calibration(d, SG_JOB_TARE, SG_MSG_TARE, t->command_seq);
}

void handle_sample(sg_device_t* d, const sg_sample_t* s) {
    ++d->counters.samples_taken;
    if (s->counts == 0 || s->counts >= SG_ADC_MAX) ++d->counters.adc_saturations;
    if (d->tare.active) tare_sample(d, s->counts);
    if (!d->streaming) return;
    // Control frames waiting means the UART is behind: a sample must not overtake them.
    if (d->control_count > 0) {
        ++d->counters.samples_dropped_tx;
        return;
    }
    sg_force_sample_t m;
    m.t_us = s->t_us;
    m.raw_counts = s->counts;
    m.force_mn = d->calibration_valid ? sg_calib_memo_force_mn(&d->memo, &d->calibration, s->counts,
                                                               d->tare_conductance)
                                      : SG_FORCE_INVALID;
    uint8_t body[SG_FORCE_SAMPLE_SIZE + 2u];
    body[0] = SG_MSG_FORCE_SAMPLE;
    const uint8_t length = sg_force_sample_encode(&m, body + 2);
    if (!send_body(d, body, length)) ++d->counters.samples_dropped_tx;
}

void load_records(sg_device_t* d) {
    const sg_device_hw_t* hw = d->hw;
    uint8_t image[SG_CALIBRATION_RECORD_SIZE];
    for (uint8_t i = 0; i < SG_CALIBRATION_RECORD_SIZE; ++i) {
        image[i] = hw->eeprom_read(hw->context, (uint16_t)(SG_CALIBRATION_RECORD_ADDRESS + i));
    }
    sg_calibration_record_t record;
    uint16_t crc = 0;
    // A record that passes its CRC but could not have been accepted by SET_CALIBRATION (model
    // none, NaN) is treated as no calibration rather than producing garbage forces.
    if (sg_calib_record_parse(image, &record, &crc) && sg_calib_usable(&record)) {
        set_calibration(d, &record, crc);
    } else {
        invalidate_calibration(d);
    }
    for (uint8_t i = 0; i < SG_SETTINGS_RECORD_SIZE; ++i) {
        image[i] = hw->eeprom_read(hw->context, (uint16_t)(SG_SETTINGS_RECORD_ADDRESS + i));
    }
    sg_settings_record_t settings;
    if (sg_settings_record_parse(image, &settings) && rate_allowed(settings.rate_hz) &&
        settings.stream_at_boot <= 1) {
        d->boot_settings = settings;
    } else {
        d->boot_settings = kDefaultSettings;
    }
}

}  // namespace

void sg_device_init(sg_device_t* d, const sg_device_hw_t* hw, uint8_t board, uint8_t reset_cause) {
    memset(d, 0, sizeof *d);
    sg_calib_memo_clear(&d->memo);  // all zeros would read as "0 counts -> 0 mN"
    d->hw = hw;
    d->board = board;
    d->reset_cause = reset_cause;
    d->samples.init();
    d->rx.init();
    sg_frame_decoder_init(&d->decoder);
    load_records(d);
    d->rate_hz = d->boot_settings.rate_hz;
    d->streaming = d->boot_settings.stream_at_boot != 0;
}

void sg_device_start(sg_device_t* d) {
    d->last_status_ms = d->hw->millis(d->hw->context);
    // A lone delimiter first: a host that saw half a frame before the reset drops that part
    // here instead of gluing it to HELLO and losing both.
    d->hw->tx_put(d->hw->context, 0x00);
    enqueue(d, SG_MSG_HELLO, 0, 0, 0);
    apply_rate(d, d->rate_hz);
    flush_control(d);
    d->wake = 1;  // the first loop() pass polls
}

void sg_device_set_tx_ring(sg_device_t* d, sg_tx_ring_t* ring, sg_tx_kick_fn kick) {
    d->tx_kick = kick;
    d->tx_ring = ring;
}

bool sg_device_busy(const sg_device_t* d) { return d->tare.active || job_running(d); }

bool sg_device_poll(sg_device_t* d) {
    bool worked = false;
    d->wake = 0;  // before the rings are read: a push from here on sets it again

    const uint8_t lost_bytes = d->rx.take_overflows();
    d->counters.rx_overflows += lost_bytes;
    const uint8_t lost_samples = d->samples.take_overflows();
    d->counters.sample_overruns += lost_samples;
    d->counters.samples_taken += lost_samples;  // converted, then lost: still a conversion

    // Bounded by what is in the ring now, so a byte flood cannot starve the samples.
    // At 1 Mbaud a byte arrives every 160 cycles, and the RX ISR takes ~65 of them, so the
    // common case (a frame byte to append) is done here inline; it is exactly what
    // sg_frame_decoder_feed does with a non-zero byte while there is room and no oversize run.
    sg_frame_decoder_t* decoder = &d->decoder;
    for (uint8_t n = d->rx.count(); n > 0; --n) {
        uint8_t byte;
        if (!d->rx.pop(&byte)) break;
        worked = true;
        if (byte != 0 && !decoder->discarding && decoder->length < SG_MAX_ENCODED) {
            decoder->buffer[decoder->length++] = byte;
            continue;
        }
        handle_byte(d, byte);
    }

    worked |= step_job(d);

    const uint32_t now = d->hw->millis(d->hw->context);
    if ((uint32_t)(now - d->last_status_ms) >= SG_STATUS_PERIOD_MS) {
        d->last_status_ms += SG_STATUS_PERIOD_MS;
        // After a stall, resume the 200 ms grid from now instead of sending a burst.
        if ((uint32_t)(now - d->last_status_ms) >= SG_STATUS_PERIOD_MS) d->last_status_ms = now;
        enqueue(d, SG_MSG_STATUS, 0, 0, 0);
        worked = true;
    }

    worked |= flush_control(d);

    for (uint8_t n = d->samples.count(); n > 0; --n) {
        sg_sample_t sample;
        if (!d->samples.pop(&sample)) break;
        handle_sample(d, &sample);
        worked = true;
    }
    // Work that no interrupt announces: control frames waiting for room in the transmit buffer
    // (the UART drains it without waking anyone up) and an EEPROM job polling eeprom_ready.
    if (d->control_count != 0 || job_running(d)) d->wake = 1;
    return worked;
}
