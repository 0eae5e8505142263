// The board's behaviour (PROTOCOL.md section 3) as a pure state machine: bytes, samples and
// milliseconds in, frames out. It owns no hardware; the AVR glue (firmware/src) and the host
// harness (firmware/test) supply the few operations below, so the same code runs on both.
#pragma once
#include <stdint.h>

#include "protocol_generated.h"
#include "sg_calib.h"
#include "sg_config.h"
#include "sg_frame.h"
#include "sg_ring.h"
#include "sg_sampler.h"

#ifndef SG_SAMPLE_RING_SIZE
#define SG_SAMPLE_RING_SIZE 16  // 15 samples: 3 ms of slack at 5 kHz
#endif
#ifndef SG_RX_RING_SIZE
#define SG_RX_RING_SIZE 64      // 63 bytes: 630 us of input at 1 Mbaud
#endif
#ifndef SG_CONTROL_QUEUE_SIZE
#define SG_CONTROL_QUEUE_SIZE 8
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

// A queued control frame. HELLO, STATUS and CALIBRATION payloads are built when the frame is
// written, which keeps an entry at 7 bytes instead of 42 (a STATUS payload is 40).
struct sg_control_entry_t {
    uint8_t msg_id;
    uint8_t command;
    uint8_t command_seq;
    uint32_t value;  // ACK value, or NACK result code
};

enum sg_eeprom_job_kind_t : uint8_t {
    SG_JOB_NONE = 0,
    SG_JOB_SET_CALIBRATION,
    SG_JOB_TARE,
    SG_JOB_CLEAR_CALIBRATION,
    SG_JOB_SETTINGS,
};

// EEPROM writes take 3.4 ms a byte on the ATmega328P; a 30-byte record written in one go would
// stall loop() for 100 ms and overflow the sample ring. So a record is written one byte per
// loop pass, only when the EEPROM is idle, then read back and compared before it counts.
struct sg_eeprom_job_t {
    sg_eeprom_job_kind_t kind;
    uint8_t length;
    uint8_t index;
    uint16_t address;
    uint8_t image[SG_CALIBRATION_RECORD_SIZE];
    uint8_t command;
    uint8_t command_seq;
    uint32_t ack_value;
};

struct sg_tare_state_t {
    bool active;
    uint8_t target;
    uint8_t taken;
    uint32_t sum;
    uint8_t command_seq;
};

// Optional direct transmit: the glue's 256-byte TX ring, whose producer the device then is. A
// frame is encoded straight into the free slots after `head` (sg_frame_encode_at), published
// with one head update, and `kick` tells the glue there is output (the AVR glue switches the
// UDRE interrupt on). Without it, frames go out byte by byte through hw->tx_put.
typedef sg_ring<uint8_t, 256> sg_tx_ring_t;
typedef void (*sg_tx_kick_fn)(void* context);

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
    sg_control_entry_t control[SG_CONTROL_QUEUE_SIZE];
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

// True when sg_device_poll would have anything to do at `now_ms`. The glue calls this with
// interrupts off after every wake-up (16 UDRE interrupts per sample at 1 Mbaud), so a wake with
// nothing to do costs a few dozen cycles instead of a full poll pass.
static inline bool sg_device_has_work(const sg_device_t* d, uint32_t now_ms) {
    return d->wake != 0 || (uint32_t)(now_ms - d->last_status_ms) >= SG_STATUS_PERIOD_MS;
}
// For the glue's ISRs, after a push.
static SG_ALWAYS_INLINE void sg_device_wake(sg_device_t* d) { d->wake = 1; }

// True when a TARE or an EEPROM write is still running (the harness uses it to settle).
bool sg_device_busy(const sg_device_t* device);
