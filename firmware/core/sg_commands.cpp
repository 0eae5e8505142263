#include "sg_commands.h"

#include <string.h>

#include "sg_calib.h"
#include "sg_device.h"

namespace {

void handle_command(sg_device_t* d, uint8_t id, uint8_t seq, const uint8_t* payload, uint8_t length) {
    switch (id) {
        case SG_MSG_HELLO_REQUEST:
            sg_tx_ack(d, id, seq, 0);
            sg_tx_enqueue(d, SG_MSG_HELLO, 0, 0, 0);
            return;
        case SG_MSG_PING:
            sg_tx_ack(d, id, seq, length);
            return;
        case SG_MSG_START_STREAM:
        case SG_MSG_STOP_STREAM: {
            const uint8_t persist = payload[0];
            if (persist > 1) return sg_tx_nack(d, id, seq, SG_RESULT_OUT_OF_RANGE);
            if (persist && sg_device_busy(d)) return sg_tx_nack(d, id, seq, SG_RESULT_BUSY);
            const bool start = id == SG_MSG_START_STREAM;
            d->streaming = start;
            const uint32_t value = start ? d->rate_hz : 0;
            if (!persist) return sg_tx_ack(d, id, seq, value);
            d->boot_settings.stream_at_boot = start ? 1 : 0;
            return sg_settings_save_settings(d, id, seq, value);
        }
        case SG_MSG_SET_RATE: {
            sg_set_rate_t m;
            sg_set_rate_decode(payload, length, &m);
            if (!sg_sampler_rate_allowed(m.rate_hz) || m.persist > 1) {
                return sg_tx_nack(d, id, seq, SG_RESULT_OUT_OF_RANGE);
            }
            if (m.persist && sg_device_busy(d)) return sg_tx_nack(d, id, seq, SG_RESULT_BUSY);
            sg_device_apply_rate(d, m.rate_hz);
            const uint32_t millihertz = sg_sampler_millihertz(d->period_cycles);
            if (!m.persist) return sg_tx_ack(d, id, seq, millihertz);
            d->boot_settings.rate_hz = m.rate_hz;
            return sg_settings_save_settings(d, id, seq, millihertz);
        }
        case SG_MSG_TARE: {
            if (!d->calibration_valid) return sg_tx_nack(d, id, seq, SG_RESULT_NOT_CALIBRATED);
            if (sg_device_busy(d)) return sg_tx_nack(d, id, seq, SG_RESULT_BUSY);
            d->tare.active = true;
            d->tare.target = payload[0] ? payload[0] : (uint8_t)SG_TARE_DEFAULT_SAMPLES;
            d->tare.taken = 0;
            d->tare.sum = 0;
            d->tare.command_seq = seq;
            return;
        }
        case SG_MSG_GET_CALIBRATION:
            sg_tx_ack(d, id, seq, d->calibration_valid ? d->calibration_crc : 0);
            sg_tx_enqueue(d, SG_MSG_CALIBRATION, 0, 0, 0);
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
            if (!sg_calib_usable(&r)) return sg_tx_nack(d, id, seq, SG_RESULT_INVALID_CALIBRATION);
            if (sg_device_busy(d)) return sg_tx_nack(d, id, seq, SG_RESULT_BUSY);
            d->job_record = r;
            return sg_settings_save_calibration(d, SG_JOB_SET_CALIBRATION, id, seq);
        }
        case SG_MSG_RESET_COUNTERS:
            memset(&d->counters, 0, sizeof d->counters);
            return sg_tx_ack(d, id, seq, 0);
        case SG_MSG_CLEAR_CALIBRATION:
            if (sg_device_busy(d)) return sg_tx_nack(d, id, seq, SG_RESULT_BUSY);
            return sg_settings_clear_calibration(d, id, seq);
        default:
            return sg_tx_nack(d, id, seq, SG_RESULT_UNKNOWN_MESSAGE);
    }
}

}  // namespace

void sg_commands_handle_byte(sg_device_t* d, uint8_t byte) {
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
                return sg_tx_nack(d, id, seq, SG_RESULT_NOT_A_COMMAND);
            }
            ++d->counters.rx_frames_ok;
            return handle_command(d, id, seq, sg_frame_payload(body), (uint8_t)(length - 4u));
        case SG_FRAME_REJECT_EMPTY:
        case SG_FRAME_REJECT_OVERSIZE:
        case SG_FRAME_REJECT_COBS:
            ++d->counters.rx_frames_rejected;
            return sg_tx_nack(d, 0, 0, SG_RESULT_FRAME_ERROR);
        case SG_FRAME_REJECT_SHORT:
        case SG_FRAME_REJECT_CRC:
            ++d->counters.rx_frames_rejected;
            return sg_tx_nack(d, id, seq, SG_RESULT_BAD_CRC);
        case SG_FRAME_REJECT_UNKNOWN_ID:
            ++d->counters.rx_frames_rejected;
            return sg_tx_nack(d, id, seq, SG_RESULT_UNKNOWN_MESSAGE);
        case SG_FRAME_REJECT_BAD_LENGTH:
            ++d->counters.rx_frames_rejected;
            // A device-to-host id is refused as such whatever its length: that is the real fault.
            return sg_tx_nack(d, id, seq,
                              sg_frame_is_command(id) ? SG_RESULT_BAD_LENGTH : SG_RESULT_NOT_A_COMMAND);
        case SG_FRAME_NONE:
            return;
    }
}

void sg_commands_tare_sample(sg_device_t* d, uint16_t counts) {
    sg_tare_state_t* t = &d->tare;
    t->sum += counts;
    if (++t->taken < t->target) return;
    t->active = false;
    const uint16_t mean = (uint16_t)((t->sum + t->target / 2u) / t->target);
    d->job_record = d->calibration;
    d->job_record.tare_counts = mean;
    sg_settings_save_calibration(d, SG_JOB_TARE, SG_MSG_TARE, t->command_seq);
}
