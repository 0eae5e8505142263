#include "sg_device.h"

#include <string.h>

namespace {

void handle_sample(sg_device_t* d, const sg_sample_t* s) {
    ++d->counters.samples_taken;
    if (s->counts == 0 || s->counts >= SG_ADC_MAX) ++d->counters.adc_saturations;
    if (d->tare.active) sg_commands_tare_sample(d, s->counts);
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
    if (!sg_tx_send_body(d, body, length)) ++d->counters.samples_dropped_tx;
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
    sg_settings_load(d);
    d->rate_hz = d->boot_settings.rate_hz;
    d->streaming = d->boot_settings.stream_at_boot != 0;
}

void sg_device_start(sg_device_t* d) {
    d->last_status_ms = d->hw->millis(d->hw->context);
    // A lone delimiter first: a host that saw half a frame before the reset drops that part
    // here instead of gluing it to HELLO and losing both.
    d->hw->tx_put(d->hw->context, 0x00);
    sg_tx_enqueue(d, SG_MSG_HELLO, 0, 0, 0);
    sg_device_apply_rate(d, d->rate_hz);
    sg_tx_flush_control(d);
    d->wake = 1;  // the first loop() pass polls
}

void sg_device_set_tx_ring(sg_device_t* d, sg_tx_ring_t* ring, sg_tx_kick_fn kick) {
    d->tx_kick = kick;
    d->tx_ring = ring;
}

bool sg_device_busy(const sg_device_t* d) { return d->tare.active || sg_settings_job_running(d); }

void sg_device_apply_rate(sg_device_t* d, uint16_t rate_hz) {
    sg_sampler_config_t config;
    sg_sampler_configure(rate_hz, &config);
    d->rate_hz = rate_hz;
    d->period_cycles = config.period_cycles;
    d->hw->set_rate(d->hw->context, &config);
}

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
        sg_commands_handle_byte(d, byte);
    }

    worked |= sg_settings_step_job(d);

    const uint32_t now = d->hw->millis(d->hw->context);
    if ((uint32_t)(now - d->last_status_ms) >= SG_STATUS_PERIOD_MS) {
        d->last_status_ms += SG_STATUS_PERIOD_MS;
        // After a stall, resume the 200 ms grid from now instead of sending a burst.
        if ((uint32_t)(now - d->last_status_ms) >= SG_STATUS_PERIOD_MS) d->last_status_ms = now;
        sg_tx_enqueue(d, SG_MSG_STATUS, 0, 0, 0);
        worked = true;
    }

    worked |= sg_tx_flush_control(d);

    for (uint8_t n = d->samples.count(); n > 0; --n) {
        sg_sample_t sample;
        if (!d->samples.pop(&sample)) break;
        handle_sample(d, &sample);
        worked = true;
    }
    // Work that no interrupt announces: control frames waiting for room in the transmit buffer
    // (the UART drains it without waking anyone up) and an EEPROM job polling eeprom_ready.
    if (d->control_count != 0 || sg_settings_job_running(d)) d->wake = 1;
    return worked;
}
