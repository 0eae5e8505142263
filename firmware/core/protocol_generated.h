// GENERATED from protocol/messages.toml by `python -m stiffgrip.protocol.generate`.
// Do not edit: change the spec and regenerate. A test fails when this file is stale.
#pragma once
#include <stdint.h>
#include <string.h>

#define SG_PROTOCOL_VERSION 1u
#define SG_SCHEMA_HASH 0xD2D5BD98ul
#define SG_FIRMWARE_MAJOR 0u
#define SG_FIRMWARE_MINOR 1u
#define SG_FIRMWARE_PATCH 0u
#define SG_MAX_PAYLOAD 252u
#define SG_MAX_BODY 256u
// COBS adds one byte per started 254-byte block.
#define SG_MAX_ENCODED 258u
#define SG_DEFAULT_RATE_HZ 1000u
#define SG_MIN_RATE_HZ 10u
#define SG_STATUS_PERIOD_MS 200u
#define SG_DEFAULT_BAUD 1000000ul
#define SG_TARE_DEFAULT_SAMPLES 64u

// Highest rate SET_RATE accepts for the baud the firmware is built for.
#define SG_MAX_RATE_FOR_BAUD(baud) ( \
    (baud) == 1000000ul ? 5000u : \
    (baud) == 500000ul ? 2500u : \
    (baud) == 250000ul ? 1250u : \
    (baud) == 115200ul ? 500u : \
    0u)

#define SG_BOARD_UNO 1u
#define SG_BOARD_NANO 2u
#define SG_BOARD_MEGA2560 3u
#define SG_BOARD_TWIN 100u

#define SG_MODEL_NONE 0u
#define SG_MODEL_COUNTS_POLYNOMIAL 1u
#define SG_MODEL_CONDUCTANCE_POLYNOMIAL 2u

#define SG_RESULT_OK 0u  // success
#define SG_RESULT_UNKNOWN_MESSAGE 1u  // the message id is not a command this firmware knows
#define SG_RESULT_BAD_LENGTH 2u  // the payload length does not match the message definition
#define SG_RESULT_BAD_CRC 3u  // the frame's CRC did not match; the frame was discarded
#define SG_RESULT_FRAME_ERROR 4u  // the frame was not valid COBS, was empty, or was longer than the maximum
#define SG_RESULT_OUT_OF_RANGE 5u  // a field value is outside its allowed range
#define SG_RESULT_INVALID_CALIBRATION 6u  // the calibration record is not usable (unknown model or non-finite coefficient)
#define SG_RESULT_EEPROM_VERIFY_FAILED 7u  // the EEPROM read-back did not match what was written; the previous record is kept
#define SG_RESULT_NOT_CALIBRATED 8u  // the command needs a valid calibration and the board has none
#define SG_RESULT_BUSY 9u  // an earlier command (for example TARE) is still running
#define SG_RESULT_NOT_A_COMMAND 10u  // the message id is device-to-host only

#define SG_MSG_HELLO 0x01u
#define SG_MSG_FORCE_SAMPLE 0x02u
#define SG_MSG_STATUS 0x03u
#define SG_MSG_ACK 0x04u
#define SG_MSG_NACK 0x05u
#define SG_MSG_CALIBRATION 0x06u
#define SG_MSG_HELLO_REQUEST 0x10u
#define SG_MSG_PING 0x11u
#define SG_MSG_START_STREAM 0x12u
#define SG_MSG_STOP_STREAM 0x13u
#define SG_MSG_SET_RATE 0x14u
#define SG_MSG_TARE 0x15u
#define SG_MSG_GET_CALIBRATION 0x16u
#define SG_MSG_SET_CALIBRATION 0x17u
#define SG_MSG_RESET_COUNTERS 0x18u
#define SG_MSG_CLEAR_CALIBRATION 0x19u

static inline uint8_t sg_put_u8(uint8_t* p, uint8_t v) { p[0] = v; return 1; }
static inline uint8_t sg_put_u16(uint8_t* p, uint16_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); return 2;
}
static inline uint8_t sg_put_u32(uint8_t* p, uint32_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
    return 4;
}
static inline uint8_t sg_put_i32(uint8_t* p, int32_t v) { return sg_put_u32(p, (uint32_t)v); }
static inline uint8_t sg_put_f32(uint8_t* p, float v) {
    uint32_t bits; memcpy(&bits, &v, 4); return sg_put_u32(p, bits);
}
static inline uint8_t sg_get_u8(const uint8_t* p) { return p[0]; }
static inline uint16_t sg_get_u16(const uint8_t* p) {
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static inline uint32_t sg_get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline int32_t sg_get_i32(const uint8_t* p) { return (int32_t)sg_get_u32(p); }
static inline float sg_get_f32(const uint8_t* p) {
    uint32_t bits = sg_get_u32(p); float v; memcpy(&v, &bits, 4); return v;
}

// HELLO (device_to_host): Sent at boot and in answer to HELLO_REQUEST. Announces who is talking.
#define SG_HELLO_SIZE 20u
#define SG_HELLO_MAX_SIZE 20u
struct sg_hello_t {
    uint8_t protocol_version;
    uint32_t schema_hash;  // hash of this spec; must equal the host's
    uint8_t firmware_major;
    uint8_t firmware_minor;
    uint8_t firmware_patch;
    uint8_t board;  // a [[boards]] id
    uint16_t sample_rate_hz;
    uint32_t baud;
    uint8_t streaming;  // 1 when FORCE_SAMPLE frames are being sent
    uint8_t calibration_valid;  // 1 when the EEPROM calibration record passed its CRC
    uint16_t calibration_crc;  // CRC of the calibration record (0 when invalid)
    uint8_t reset_cause;  // MCUSR at boot: 1 power-on, 2 external, 4 brown-out, 8 watchdog
};
// Writes the payload into out (room for SG_HELLO_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_hello_encode(const sg_hello_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->protocol_version);
    n += sg_put_u32(out + n, m->schema_hash);
    n += sg_put_u8(out + n, m->firmware_major);
    n += sg_put_u8(out + n, m->firmware_minor);
    n += sg_put_u8(out + n, m->firmware_patch);
    n += sg_put_u8(out + n, m->board);
    n += sg_put_u16(out + n, m->sample_rate_hz);
    n += sg_put_u32(out + n, m->baud);
    n += sg_put_u8(out + n, m->streaming);
    n += sg_put_u8(out + n, m->calibration_valid);
    n += sg_put_u16(out + n, m->calibration_crc);
    n += sg_put_u8(out + n, m->reset_cause);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_hello_decode(const uint8_t* in, uint8_t length, sg_hello_t* m) {
    if (length != 20) return false;
    uint8_t n = 0;
    m->protocol_version = sg_get_u8(in + n); n += 1;
    m->schema_hash = sg_get_u32(in + n); n += 4;
    m->firmware_major = sg_get_u8(in + n); n += 1;
    m->firmware_minor = sg_get_u8(in + n); n += 1;
    m->firmware_patch = sg_get_u8(in + n); n += 1;
    m->board = sg_get_u8(in + n); n += 1;
    m->sample_rate_hz = sg_get_u16(in + n); n += 2;
    m->baud = sg_get_u32(in + n); n += 4;
    m->streaming = sg_get_u8(in + n); n += 1;
    m->calibration_valid = sg_get_u8(in + n); n += 1;
    m->calibration_crc = sg_get_u16(in + n); n += 2;
    m->reset_cause = sg_get_u8(in + n); n += 1;
    return true;
}

// FORCE_SAMPLE (device_to_host): One ADC sample. t_us is the scheduled sampling instant on the MCU clock.
#define SG_FORCE_SAMPLE_SIZE 10u
#define SG_FORCE_SAMPLE_MAX_SIZE 10u
struct sg_force_sample_t {
    uint32_t t_us;  // MCU time in microseconds, wraps every 2^32 us (71.6 min)
    uint16_t raw_counts;  // 10-bit ADC reading, 0..1023
    int32_t force_mn;  // calibrated force in millinewtons; INT32_MIN when invalid
};
// Writes the payload into out (room for SG_FORCE_SAMPLE_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_force_sample_encode(const sg_force_sample_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u32(out + n, m->t_us);
    n += sg_put_u16(out + n, m->raw_counts);
    n += sg_put_i32(out + n, m->force_mn);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_force_sample_decode(const uint8_t* in, uint8_t length, sg_force_sample_t* m) {
    if (length != 10) return false;
    uint8_t n = 0;
    m->t_us = sg_get_u32(in + n); n += 4;
    m->raw_counts = sg_get_u16(in + n); n += 2;
    m->force_mn = sg_get_i32(in + n); n += 4;
    return true;
}

// STATUS (device_to_host): Heartbeat every status_period_ms, streaming or not.
#define SG_STATUS_SIZE 40u
#define SG_STATUS_MAX_SIZE 40u
struct sg_status_t {
    uint32_t uptime_ms;
    uint32_t samples_taken;  // conversions completed since boot or RESET_COUNTERS
    uint32_t samples_dropped_tx;  // samples not sent because the transmit buffer was full
    uint32_t sample_overruns;  // samples lost because the ISR-to-loop ring was full
    uint32_t rx_frames_ok;
    uint32_t rx_frames_rejected;  // bad CRC, bad COBS, oversize, empty, unknown id, bad length
    uint32_t rx_overflows;  // received bytes lost because the receive ring was full
    uint32_t adc_saturations;  // samples at 0 or 1023 counts
    uint32_t control_overflows;  // ACK/NACK/HELLO/STATUS frames lost because the control queue was full
    uint16_t sample_rate_hz;
    uint8_t streaming;
    uint8_t calibration_valid;
};
// Writes the payload into out (room for SG_STATUS_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_status_encode(const sg_status_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u32(out + n, m->uptime_ms);
    n += sg_put_u32(out + n, m->samples_taken);
    n += sg_put_u32(out + n, m->samples_dropped_tx);
    n += sg_put_u32(out + n, m->sample_overruns);
    n += sg_put_u32(out + n, m->rx_frames_ok);
    n += sg_put_u32(out + n, m->rx_frames_rejected);
    n += sg_put_u32(out + n, m->rx_overflows);
    n += sg_put_u32(out + n, m->adc_saturations);
    n += sg_put_u32(out + n, m->control_overflows);
    n += sg_put_u16(out + n, m->sample_rate_hz);
    n += sg_put_u8(out + n, m->streaming);
    n += sg_put_u8(out + n, m->calibration_valid);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_status_decode(const uint8_t* in, uint8_t length, sg_status_t* m) {
    if (length != 40) return false;
    uint8_t n = 0;
    m->uptime_ms = sg_get_u32(in + n); n += 4;
    m->samples_taken = sg_get_u32(in + n); n += 4;
    m->samples_dropped_tx = sg_get_u32(in + n); n += 4;
    m->sample_overruns = sg_get_u32(in + n); n += 4;
    m->rx_frames_ok = sg_get_u32(in + n); n += 4;
    m->rx_frames_rejected = sg_get_u32(in + n); n += 4;
    m->rx_overflows = sg_get_u32(in + n); n += 4;
    m->adc_saturations = sg_get_u32(in + n); n += 4;
    m->control_overflows = sg_get_u32(in + n); n += 4;
    m->sample_rate_hz = sg_get_u16(in + n); n += 2;
    m->streaming = sg_get_u8(in + n); n += 1;
    m->calibration_valid = sg_get_u8(in + n); n += 1;
    return true;
}

// ACK (device_to_host): A command succeeded. value is command-specific (see PROTOCOL.md).
#define SG_ACK_SIZE 6u
#define SG_ACK_MAX_SIZE 6u
struct sg_ack_t {
    uint8_t command;  // msg_id of the command
    uint8_t command_seq;  // seq of the command frame
    uint32_t value;
};
// Writes the payload into out (room for SG_ACK_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_ack_encode(const sg_ack_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->command);
    n += sg_put_u8(out + n, m->command_seq);
    n += sg_put_u32(out + n, m->value);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_ack_decode(const uint8_t* in, uint8_t length, sg_ack_t* m) {
    if (length != 6) return false;
    uint8_t n = 0;
    m->command = sg_get_u8(in + n); n += 1;
    m->command_seq = sg_get_u8(in + n); n += 1;
    m->value = sg_get_u32(in + n); n += 4;
    return true;
}

// NACK (device_to_host): A command or frame was refused.
#define SG_NACK_SIZE 3u
#define SG_NACK_MAX_SIZE 3u
struct sg_nack_t {
    uint8_t command;  // msg_id of the refused frame (0 when it could not be read)
    uint8_t command_seq;
    uint8_t result;  // a [[results]] code
};
// Writes the payload into out (room for SG_NACK_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_nack_encode(const sg_nack_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->command);
    n += sg_put_u8(out + n, m->command_seq);
    n += sg_put_u8(out + n, m->result);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_nack_decode(const uint8_t* in, uint8_t length, sg_nack_t* m) {
    if (length != 3) return false;
    uint8_t n = 0;
    m->command = sg_get_u8(in + n); n += 1;
    m->command_seq = sg_get_u8(in + n); n += 1;
    m->result = sg_get_u8(in + n); n += 1;
    return true;
}

// CALIBRATION (device_to_host): The calibration record, sent after the ACK of GET_CALIBRATION.
#define SG_CALIBRATION_SIZE 30u
#define SG_CALIBRATION_MAX_SIZE 30u
struct sg_calibration_t {
    uint8_t valid;
    uint16_t crc;
    uint8_t model;  // a [[calibration_models]] id
    uint16_t tare_counts;
    float c0;  // newtons
    float c1;  // newtons per unit of x
    float c2;  // newtons per unit of x^2
    float c3;  // newtons per unit of x^3
    uint32_t sensor_id;
    uint32_t created_unix;  // seconds since 1970, set by the host
};
// Writes the payload into out (room for SG_CALIBRATION_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_calibration_encode(const sg_calibration_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->valid);
    n += sg_put_u16(out + n, m->crc);
    n += sg_put_u8(out + n, m->model);
    n += sg_put_u16(out + n, m->tare_counts);
    n += sg_put_f32(out + n, m->c0);
    n += sg_put_f32(out + n, m->c1);
    n += sg_put_f32(out + n, m->c2);
    n += sg_put_f32(out + n, m->c3);
    n += sg_put_u32(out + n, m->sensor_id);
    n += sg_put_u32(out + n, m->created_unix);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_calibration_decode(const uint8_t* in, uint8_t length, sg_calibration_t* m) {
    if (length != 30) return false;
    uint8_t n = 0;
    m->valid = sg_get_u8(in + n); n += 1;
    m->crc = sg_get_u16(in + n); n += 2;
    m->model = sg_get_u8(in + n); n += 1;
    m->tare_counts = sg_get_u16(in + n); n += 2;
    m->c0 = sg_get_f32(in + n); n += 4;
    m->c1 = sg_get_f32(in + n); n += 4;
    m->c2 = sg_get_f32(in + n); n += 4;
    m->c3 = sg_get_f32(in + n); n += 4;
    m->sensor_id = sg_get_u32(in + n); n += 4;
    m->created_unix = sg_get_u32(in + n); n += 4;
    return true;
}

// HELLO_REQUEST (host_to_device): ACK (value 0), then HELLO.
#define SG_HELLO_REQUEST_SIZE 0u
#define SG_HELLO_REQUEST_MAX_SIZE 0u
struct sg_hello_request_t {
    uint8_t unused;
};
// Writes the payload into out (room for SG_HELLO_REQUEST_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_hello_request_encode(const sg_hello_request_t* m, uint8_t* out) {
    uint8_t n = 0;
    (void)m; (void)out;
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_hello_request_decode(const uint8_t* in, uint8_t length, sg_hello_request_t* m) {
    if (length != 0) return false;
    uint8_t n = 0;
    (void)in; (void)m; (void)n;
    return true;
}

// PING (host_to_device): ACK with value = number of data bytes received. data is opaque.
#define SG_PING_SIZE 0u
#define SG_PING_MAX_SIZE 252u
struct sg_ping_t {
    uint8_t data_length;
    uint8_t data[252];
};
// Writes the payload into out (room for SG_PING_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_ping_encode(const sg_ping_t* m, uint8_t* out) {
    uint8_t n = 0;
    for (uint8_t i = 0; i < m->data_length; ++i) out[n++] = m->data[i];
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_ping_decode(const uint8_t* in, uint8_t length, sg_ping_t* m) {
    uint8_t n = 0;
    m->data_length = (uint8_t)(length - n);
    for (uint8_t i = 0; i < m->data_length; ++i) m->data[i] = in[n + i];
    return true;
}

// START_STREAM (host_to_device): ACK (value = sample rate in Hz); FORCE_SAMPLE frames follow.
#define SG_START_STREAM_SIZE 1u
#define SG_START_STREAM_MAX_SIZE 1u
struct sg_start_stream_t {
    uint8_t persist;  // 1: also stream at boot (kept in EEPROM)
};
// Writes the payload into out (room for SG_START_STREAM_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_start_stream_encode(const sg_start_stream_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->persist);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_start_stream_decode(const uint8_t* in, uint8_t length, sg_start_stream_t* m) {
    if (length != 1) return false;
    uint8_t n = 0;
    m->persist = sg_get_u8(in + n); n += 1;
    return true;
}

// STOP_STREAM (host_to_device): ACK (value 0). Sampling and counters go on; only the sending stops.
#define SG_STOP_STREAM_SIZE 1u
#define SG_STOP_STREAM_MAX_SIZE 1u
struct sg_stop_stream_t {
    uint8_t persist;  // 1: also stay quiet at boot (kept in EEPROM)
};
// Writes the payload into out (room for SG_STOP_STREAM_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_stop_stream_encode(const sg_stop_stream_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->persist);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_stop_stream_decode(const uint8_t* in, uint8_t length, sg_stop_stream_t* m) {
    if (length != 1) return false;
    uint8_t n = 0;
    m->persist = sg_get_u8(in + n); n += 1;
    return true;
}

// SET_RATE (host_to_device): ACK with value = rate in millihertz actually set; NACK out_of_range outside min..max.
#define SG_SET_RATE_SIZE 3u
#define SG_SET_RATE_MAX_SIZE 3u
struct sg_set_rate_t {
    uint16_t rate_hz;
    uint8_t persist;  // 1: also keep as the boot default in EEPROM
};
// Writes the payload into out (room for SG_SET_RATE_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_set_rate_encode(const sg_set_rate_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u16(out + n, m->rate_hz);
    n += sg_put_u8(out + n, m->persist);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_set_rate_decode(const uint8_t* in, uint8_t length, sg_set_rate_t* m) {
    if (length != 3) return false;
    uint8_t n = 0;
    m->rate_hz = sg_get_u16(in + n); n += 2;
    m->persist = sg_get_u8(in + n); n += 1;
    return true;
}

// TARE (host_to_device): Average the next `samples` conversions (0 = tare_default_samples) into tare_counts, store it, then ACK with value = tare_counts.
#define SG_TARE_SIZE 1u
#define SG_TARE_MAX_SIZE 1u
struct sg_tare_t {
    uint8_t samples;
};
// Writes the payload into out (room for SG_TARE_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_tare_encode(const sg_tare_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->samples);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_tare_decode(const uint8_t* in, uint8_t length, sg_tare_t* m) {
    if (length != 1) return false;
    uint8_t n = 0;
    m->samples = sg_get_u8(in + n); n += 1;
    return true;
}

// GET_CALIBRATION (host_to_device): ACK (value = record CRC), then CALIBRATION.
#define SG_GET_CALIBRATION_SIZE 0u
#define SG_GET_CALIBRATION_MAX_SIZE 0u
struct sg_get_calibration_t {
    uint8_t unused;
};
// Writes the payload into out (room for SG_GET_CALIBRATION_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_get_calibration_encode(const sg_get_calibration_t* m, uint8_t* out) {
    uint8_t n = 0;
    (void)m; (void)out;
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_get_calibration_decode(const uint8_t* in, uint8_t length, sg_get_calibration_t* m) {
    if (length != 0) return false;
    uint8_t n = 0;
    (void)in; (void)m; (void)n;
    return true;
}

// SET_CALIBRATION (host_to_device): Write, read back and verify the record in EEPROM; ACK with value = new record CRC.
#define SG_SET_CALIBRATION_SIZE 27u
#define SG_SET_CALIBRATION_MAX_SIZE 27u
struct sg_set_calibration_t {
    uint8_t model;
    uint16_t tare_counts;
    float c0;
    float c1;
    float c2;
    float c3;
    uint32_t sensor_id;
    uint32_t created_unix;
};
// Writes the payload into out (room for SG_SET_CALIBRATION_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_set_calibration_encode(const sg_set_calibration_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->model);
    n += sg_put_u16(out + n, m->tare_counts);
    n += sg_put_f32(out + n, m->c0);
    n += sg_put_f32(out + n, m->c1);
    n += sg_put_f32(out + n, m->c2);
    n += sg_put_f32(out + n, m->c3);
    n += sg_put_u32(out + n, m->sensor_id);
    n += sg_put_u32(out + n, m->created_unix);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_set_calibration_decode(const uint8_t* in, uint8_t length, sg_set_calibration_t* m) {
    if (length != 27) return false;
    uint8_t n = 0;
    m->model = sg_get_u8(in + n); n += 1;
    m->tare_counts = sg_get_u16(in + n); n += 2;
    m->c0 = sg_get_f32(in + n); n += 4;
    m->c1 = sg_get_f32(in + n); n += 4;
    m->c2 = sg_get_f32(in + n); n += 4;
    m->c3 = sg_get_f32(in + n); n += 4;
    m->sensor_id = sg_get_u32(in + n); n += 4;
    m->created_unix = sg_get_u32(in + n); n += 4;
    return true;
}

// RESET_COUNTERS (host_to_device): Zero every STATUS counter except uptime; ACK (value 0).
#define SG_RESET_COUNTERS_SIZE 0u
#define SG_RESET_COUNTERS_MAX_SIZE 0u
struct sg_reset_counters_t {
    uint8_t unused;
};
// Writes the payload into out (room for SG_RESET_COUNTERS_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_reset_counters_encode(const sg_reset_counters_t* m, uint8_t* out) {
    uint8_t n = 0;
    (void)m; (void)out;
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_reset_counters_decode(const uint8_t* in, uint8_t length, sg_reset_counters_t* m) {
    if (length != 0) return false;
    uint8_t n = 0;
    (void)in; (void)m; (void)n;
    return true;
}

// CLEAR_CALIBRATION (host_to_device): Erase the calibration record; the board reports itself uncalibrated. ACK (value 0).
#define SG_CLEAR_CALIBRATION_SIZE 0u
#define SG_CLEAR_CALIBRATION_MAX_SIZE 0u
struct sg_clear_calibration_t {
    uint8_t unused;
};
// Writes the payload into out (room for SG_CLEAR_CALIBRATION_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_clear_calibration_encode(const sg_clear_calibration_t* m, uint8_t* out) {
    uint8_t n = 0;
    (void)m; (void)out;
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_clear_calibration_decode(const uint8_t* in, uint8_t length, sg_clear_calibration_t* m) {
    if (length != 0) return false;
    uint8_t n = 0;
    (void)in; (void)m; (void)n;
    return true;
}

// EEPROM record calibration_record: version byte, fields, crc16.
#define SG_CALIBRATION_RECORD_VERSION 1u
#define SG_CALIBRATION_RECORD_ADDRESS 0u
#define SG_CALIBRATION_RECORD_FIELDS_SIZE 27u
#define SG_CALIBRATION_RECORD_SIZE 30u
#define SG_CALIBRATION_RECORD_MAX_SIZE 27u
struct sg_calibration_record_t {
    uint8_t model;
    uint16_t tare_counts;
    float c0;
    float c1;
    float c2;
    float c3;
    uint32_t sensor_id;
    uint32_t created_unix;
};
// Writes the payload into out (room for SG_CALIBRATION_RECORD_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_calibration_record_encode(const sg_calibration_record_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u8(out + n, m->model);
    n += sg_put_u16(out + n, m->tare_counts);
    n += sg_put_f32(out + n, m->c0);
    n += sg_put_f32(out + n, m->c1);
    n += sg_put_f32(out + n, m->c2);
    n += sg_put_f32(out + n, m->c3);
    n += sg_put_u32(out + n, m->sensor_id);
    n += sg_put_u32(out + n, m->created_unix);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_calibration_record_decode(const uint8_t* in, uint8_t length, sg_calibration_record_t* m) {
    if (length != 27) return false;
    uint8_t n = 0;
    m->model = sg_get_u8(in + n); n += 1;
    m->tare_counts = sg_get_u16(in + n); n += 2;
    m->c0 = sg_get_f32(in + n); n += 4;
    m->c1 = sg_get_f32(in + n); n += 4;
    m->c2 = sg_get_f32(in + n); n += 4;
    m->c3 = sg_get_f32(in + n); n += 4;
    m->sensor_id = sg_get_u32(in + n); n += 4;
    m->created_unix = sg_get_u32(in + n); n += 4;
    return true;
}

// EEPROM record settings_record: version byte, fields, crc16.
#define SG_SETTINGS_RECORD_VERSION 1u
#define SG_SETTINGS_RECORD_ADDRESS 64u
#define SG_SETTINGS_RECORD_FIELDS_SIZE 3u
#define SG_SETTINGS_RECORD_SIZE 6u
#define SG_SETTINGS_RECORD_MAX_SIZE 3u
struct sg_settings_record_t {
    uint16_t rate_hz;
    uint8_t stream_at_boot;
};
// Writes the payload into out (room for SG_SETTINGS_RECORD_MAX_SIZE bytes); returns its length.
static inline uint8_t sg_settings_record_encode(const sg_settings_record_t* m, uint8_t* out) {
    uint8_t n = 0;
    n += sg_put_u16(out + n, m->rate_hz);
    n += sg_put_u8(out + n, m->stream_at_boot);
    return n;
}
// Reads a payload; returns false when its length does not match the definition.
static inline bool sg_settings_record_decode(const uint8_t* in, uint8_t length, sg_settings_record_t* m) {
    if (length != 3) return false;
    uint8_t n = 0;
    m->rate_hz = sg_get_u16(in + n); n += 2;
    m->stream_at_boot = sg_get_u8(in + n); n += 1;
    return true;
}
