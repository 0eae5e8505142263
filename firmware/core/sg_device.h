// The board's behaviour (PROTOCOL.md section 3) as a pure state machine: bytes, samples and
// milliseconds in, frames out. It owns no hardware; the AVR glue (firmware/src) and the host
// harness (firmware/test) supply the few operations below, so the same code runs on both.
//
// This file holds the device's state, its public API and the poll loop (sg_device.cpp). The
// jobs the loop hands work to, each in its own file as grbl splits them:
//   sg_commands   received bytes -> frames -> commands, and TARE's averaging;
//   sg_settings   the EEPROM records: boot load, byte-per-pass write jobs, read-back;
//   sg_tx_queue   frames into the TX ring in seq order, the control queue ahead of samples.
#pragma once
#include <stdint.h>

#include "protocol_generated.h"
#include "sg_calib.h"
#include "sg_commands.h"
#include "sg_config.h"
#include "sg_frame.h"
#include "sg_ring.h"
#include "sg_sampler.h"
#include "sg_settings.h"
#include "sg_tx_queue.h"

#ifndef SG_SAMPLE_RING_SIZE
#define SG_SAMPLE_RING_SIZE 16  // 15 samples: 3 ms of slack at 5 kHz
#endif
#ifndef SG_RX_RING_SIZE
#define SG_RX_RING_SIZE 64      // 63 bytes: 630 us of input at 1 Mbaud
#endif

struct sg_sample_t {
    uint32_t t_us;    // scheduled sampling instant
    uint16_t counts;  // ADC result
};

struct sg_device_hw_t {
    void* context;
    uint16_t (*tx_free)(void* context);             // bytes the transmit buffer can take now
    void (*tx_put)(void* context, uint8_t byte);    // only called when tx_free said there is room
    uint32_t (*millis)(void* context);
    bool (*eeprom_ready)(void* context);            // no write in progress
    uint8_t (*eeprom_read)(void* context, uint16_t address);
    void (*eeprom_write)(void* context, uint16_t address, uint8_t value);  // starts one write
    // New sampling period; the glue switches at the next Timer1 compare so t_us stays exact.
    void (*set_rate)(void* context, const sg_sampler_config_t* config);
};

struct sg_counters_t {
    uint32_t samples_taken;
    uint32_t samples_dropped_tx;
    uint32_t sample_overruns;
    uint32_t rx_frames_ok;
    uint32_t rx_frames_rejected;
    uint32_t rx_overflows;
    uint32_t adc_saturations;
    uint32_t control_overflows;
};

struct sg_device_t {
    const sg_device_hw_t* hw;
    sg_tx_ring_t* tx_ring;    // null: byte by byte through hw->tx_put
    sg_tx_kick_fn tx_kick;
    // Filled by ISRs (the glue) or the harness, drained by sg_device_poll.
    sg_ring<sg_sample_t, SG_SAMPLE_RING_SIZE> samples;
    sg_ring<uint8_t, SG_RX_RING_SIZE> rx;
    // Set by the glue's ISRs after each push into `samples` or `rx`, and by sg_device_poll when
    // it has to run again (control frames waiting for room, an EEPROM job); cleared at the start
    // of each poll, before the rings are looked at, so no push can be missed.
    volatile uint8_t wake;

    sg_frame_decoder_t decoder;
    sg_control_entry_t control[SG_CONTROL_QUEUE_LENGTH];  // a ring: head, count
    uint8_t control_head;
    uint8_t control_count;
    uint8_t tx_seq;

    uint8_t board;
    uint8_t reset_cause;
    uint16_t rate_hz;
    uint32_t period_cycles;
    bool streaming;
    sg_settings_record_t boot_settings;  // what the EEPROM settings record says (or defaults)

    sg_calibration_record_t calibration;
    bool calibration_valid;
    uint16_t calibration_crc;
    float tare_conductance;  // g(tare_counts), cached: it is the same float every sample
    sg_calib_memo_t memo;    // force_mn per recent count, for the calibration in force

    sg_counters_t counters;
    uint32_t last_status_ms;
    sg_tare_state_t tare;
    sg_eeprom_job_t job;
    sg_calibration_record_t job_record;  // the record a calibration job commits on success
};

// Reads the EEPROM records and resets all state; the rings are emptied.
void sg_device_init(sg_device_t* device, const sg_device_hw_t* hw, uint8_t board,
                    uint8_t reset_cause);
// Queues HELLO and starts the sampler at the boot rate. Call once the glue can take frames.
void sg_device_start(sg_device_t* device);
// One loop() pass. Never waits. Returns true when it did anything (the glue sleeps otherwise).
bool sg_device_poll(sg_device_t* device);
// After sg_device_init (which clears it). `ring` must not be written by anyone else.
void sg_device_set_tx_ring(sg_device_t* device, sg_tx_ring_t* ring, sg_tx_kick_fn kick);

// True when sg_device_poll would have anything to do at `now_ms` (the low 16 bits of the
// millisecond clock are enough: the STATUS period is far below 65 s, and poll keeps
// last_status_ms within a period of now). The glue calls this with interrupts off after every
// wake-up (16 UDRE interrupts per sample at 1 Mbaud), so a wake with nothing to do costs a few
// dozen cycles instead of a full poll pass, and 16-bit arithmetic keeps them few.
static inline bool sg_device_has_work(const sg_device_t* d, uint16_t now_ms) {
    return d->wake != 0 || (uint16_t)(now_ms - (uint16_t)d->last_status_ms) >= SG_STATUS_PERIOD_MS;
}
// For the glue's ISRs, after a push.
static SG_ALWAYS_INLINE void sg_device_wake(sg_device_t* d) { d->wake = 1; }

// True when a TARE or an EEPROM write is still running: the commands that start either answer
// busy meanwhile (and the harness uses it to settle).
bool sg_device_busy(const sg_device_t* device);

// For the core's own files (sg_commands, sg_device_start): sets the sampling rate now and tells
// the glue; the caller has checked sg_sampler_rate_allowed.
void sg_device_apply_rate(sg_device_t* device, uint16_t rate_hz);
