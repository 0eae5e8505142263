// GENERATED from protocol/messages.toml by `python -m stiffgrip.protocol.generate`.
// Do not edit: change the spec and regenerate. A test fails when this file is stale.
// Each message and EEPROM record is a field list, X(type, name) per field in wire order,
// which SG_PAYLOAD (sg_wire.h) turns into sg_<name>_t, sg_<name>_encode and
// sg_<name>_decode. PROTOCOL.md lists every field with its meaning.
#pragma once
#include <stdint.h>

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

// The MCU clock and Timer1 ([sampler]); sg_sampler_configure applies the period rule.
#define SG_F_CPU_HZ 16000000ul
#define SG_TIMER1_PRESCALERS 1u, 8u, 64u, 256u, 1024u
#define SG_TIMER1_PRESCALER_COUNT 5u
#define SG_TIMER1_MAX_COUNT 65536ul
// The bounded output buffers ([buffers]).
#define SG_TX_RING_BYTES 256u
#define SG_CONTROL_QUEUE_LENGTH 8u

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

// Payload bytes of each message: the fixed fields, and the most it may carry.
#define SG_HELLO_SIZE 20u
#define SG_HELLO_MAX_SIZE 20u
#define SG_FORCE_SAMPLE_SIZE 10u
#define SG_FORCE_SAMPLE_MAX_SIZE 10u
#define SG_STATUS_SIZE 40u
#define SG_STATUS_MAX_SIZE 40u
#define SG_ACK_SIZE 6u
#define SG_ACK_MAX_SIZE 6u
#define SG_NACK_SIZE 3u
#define SG_NACK_MAX_SIZE 3u
#define SG_CALIBRATION_SIZE 30u
#define SG_CALIBRATION_MAX_SIZE 30u
#define SG_HELLO_REQUEST_SIZE 0u
#define SG_HELLO_REQUEST_MAX_SIZE 0u
#define SG_PING_SIZE 0u
#define SG_PING_MAX_SIZE 252u
#define SG_START_STREAM_SIZE 1u
#define SG_START_STREAM_MAX_SIZE 1u
#define SG_STOP_STREAM_SIZE 1u
#define SG_STOP_STREAM_MAX_SIZE 1u
#define SG_SET_RATE_SIZE 3u
#define SG_SET_RATE_MAX_SIZE 3u
#define SG_TARE_SIZE 1u
#define SG_TARE_MAX_SIZE 1u
#define SG_GET_CALIBRATION_SIZE 0u
#define SG_GET_CALIBRATION_MAX_SIZE 0u
#define SG_SET_CALIBRATION_SIZE 27u
#define SG_SET_CALIBRATION_MAX_SIZE 27u
#define SG_RESET_COUNTERS_SIZE 0u
#define SG_RESET_COUNTERS_MAX_SIZE 0u
#define SG_CLEAR_CALIBRATION_SIZE 0u
#define SG_CLEAR_CALIBRATION_MAX_SIZE 0u

// EEPROM records: version byte, fields, crc16 (FIELDS_SIZE counts the fields).
#define SG_CALIBRATION_RECORD_VERSION 1u
#define SG_CALIBRATION_RECORD_ADDRESS 0u
#define SG_CALIBRATION_RECORD_FIELDS_SIZE 27u
#define SG_CALIBRATION_RECORD_SIZE 30u
#define SG_SETTINGS_RECORD_VERSION 1u
#define SG_SETTINGS_RECORD_ADDRESS 64u
#define SG_SETTINGS_RECORD_FIELDS_SIZE 3u
#define SG_SETTINGS_RECORD_SIZE 6u

#include "sg_wire.h"

// HELLO (device_to_host): Sent at boot and in answer to HELLO_REQUEST. Announces who is talking.
//   schema_hash: hash of this spec; must equal the host's
//   board: a [[boards]] id
//   streaming: 1 when FORCE_SAMPLE frames are being sent
//   calibration_valid: 1 when the EEPROM calibration record passed its CRC
//   calibration_crc: CRC of the calibration record (0 when invalid)
//   reset_cause: MCUSR at boot: 1 power-on, 2 external, 4 brown-out, 8 watchdog
#define SG_HELLO_FIELDS(X) X(u8, protocol_version) X(u32, schema_hash) X(u8, firmware_major) X(u8, firmware_minor) X(u8, firmware_patch) X(u8, board) X(u16, sample_rate_hz) X(u32, baud) X(u8, streaming) X(u8, calibration_valid) X(u16, calibration_crc) X(u8, reset_cause)
SG_PAYLOAD(sg_hello, SG_HELLO_FIELDS, SG_NO_TAIL, SG_HELLO_SIZE, SG_HELLO_MAX_SIZE)

// FORCE_SAMPLE (device_to_host): One ADC sample. t_us is the scheduled sampling instant on the MCU clock.
//   t_us: MCU time in microseconds, wraps every 2^32 us (71.6 min)
//   raw_counts: 10-bit ADC reading, 0..1023
//   force_mn: calibrated force in millinewtons; INT32_MIN when invalid
#define SG_FORCE_SAMPLE_FIELDS(X) X(u32, t_us) X(u16, raw_counts) X(i32, force_mn)
SG_PAYLOAD(sg_force_sample, SG_FORCE_SAMPLE_FIELDS, SG_NO_TAIL, SG_FORCE_SAMPLE_SIZE, SG_FORCE_SAMPLE_MAX_SIZE)

// STATUS (device_to_host): Heartbeat every status_period_ms, streaming or not.
//   samples_taken: conversions completed since boot or RESET_COUNTERS
//   samples_dropped_tx: samples not sent because the transmit buffer was full
//   sample_overruns: samples lost because the ISR-to-loop ring was full
//   rx_frames_rejected: bad CRC, bad COBS, oversize, empty, unknown id, bad length
//   rx_overflows: received bytes lost because the receive ring was full
//   adc_saturations: samples at 0 or 1023 counts
//   control_overflows: ACK/NACK/HELLO/STATUS frames lost because the control queue was full
#define SG_STATUS_FIELDS(X) X(u32, uptime_ms) X(u32, samples_taken) X(u32, samples_dropped_tx) X(u32, sample_overruns) X(u32, rx_frames_ok) X(u32, rx_frames_rejected) X(u32, rx_overflows) X(u32, adc_saturations) X(u32, control_overflows) X(u16, sample_rate_hz) X(u8, streaming) X(u8, calibration_valid)
SG_PAYLOAD(sg_status, SG_STATUS_FIELDS, SG_NO_TAIL, SG_STATUS_SIZE, SG_STATUS_MAX_SIZE)

// ACK (device_to_host): A command succeeded. value is command-specific (see PROTOCOL.md).
//   command: msg_id of the command
//   command_seq: seq of the command frame
#define SG_ACK_FIELDS(X) X(u8, command) X(u8, command_seq) X(u32, value)
SG_PAYLOAD(sg_ack, SG_ACK_FIELDS, SG_NO_TAIL, SG_ACK_SIZE, SG_ACK_MAX_SIZE)

// NACK (device_to_host): A command or frame was refused.
//   command: msg_id of the refused frame (0 when it could not be read)
//   result: a [[results]] code
#define SG_NACK_FIELDS(X) X(u8, command) X(u8, command_seq) X(u8, result)
SG_PAYLOAD(sg_nack, SG_NACK_FIELDS, SG_NO_TAIL, SG_NACK_SIZE, SG_NACK_MAX_SIZE)

// CALIBRATION (device_to_host): The calibration record, sent after the ACK of GET_CALIBRATION.
//   model: a [[calibration_models]] id
//   c0: newtons
//   c1: newtons per unit of x
//   c2: newtons per unit of x^2
//   c3: newtons per unit of x^3
//   created_unix: seconds since 1970, set by the host
#define SG_CALIBRATION_FIELDS(X) X(u8, valid) X(u16, crc) X(u8, model) X(u16, tare_counts) X(f32, c0) X(f32, c1) X(f32, c2) X(f32, c3) X(u32, sensor_id) X(u32, created_unix)
SG_PAYLOAD(sg_calibration, SG_CALIBRATION_FIELDS, SG_NO_TAIL, SG_CALIBRATION_SIZE, SG_CALIBRATION_MAX_SIZE)

// HELLO_REQUEST (host_to_device): ACK (value 0), then HELLO.
#define SG_HELLO_REQUEST_FIELDS(X)
SG_PAYLOAD(sg_hello_request, SG_HELLO_REQUEST_FIELDS, SG_NO_TAIL, SG_HELLO_REQUEST_SIZE, SG_HELLO_REQUEST_MAX_SIZE)

// PING (host_to_device): ACK with value = number of data bytes received. data is opaque.
#define SG_PING_FIELDS(X)
#define SG_PING_TAIL(X) X(data)
SG_PAYLOAD(sg_ping, SG_PING_FIELDS, SG_PING_TAIL, SG_PING_SIZE, SG_PING_MAX_SIZE)

// START_STREAM (host_to_device): ACK (value = sample rate in Hz); FORCE_SAMPLE frames follow.
//   persist: 1: also stream at boot (kept in EEPROM)
#define SG_START_STREAM_FIELDS(X) X(u8, persist)
SG_PAYLOAD(sg_start_stream, SG_START_STREAM_FIELDS, SG_NO_TAIL, SG_START_STREAM_SIZE, SG_START_STREAM_MAX_SIZE)

// STOP_STREAM (host_to_device): ACK (value 0). Sampling and counters go on; only the sending stops.
//   persist: 1: also stay quiet at boot (kept in EEPROM)
#define SG_STOP_STREAM_FIELDS(X) X(u8, persist)
SG_PAYLOAD(sg_stop_stream, SG_STOP_STREAM_FIELDS, SG_NO_TAIL, SG_STOP_STREAM_SIZE, SG_STOP_STREAM_MAX_SIZE)

// SET_RATE (host_to_device): ACK with value = rate in millihertz actually set; NACK out_of_range outside min..max.
//   persist: 1: also keep as the boot default in EEPROM
#define SG_SET_RATE_FIELDS(X) X(u16, rate_hz) X(u8, persist)
SG_PAYLOAD(sg_set_rate, SG_SET_RATE_FIELDS, SG_NO_TAIL, SG_SET_RATE_SIZE, SG_SET_RATE_MAX_SIZE)

// TARE (host_to_device): Average the next `samples` conversions (0 = tare_default_samples) into tare_counts, store it, then ACK with value = tare_counts.
#define SG_TARE_FIELDS(X) X(u8, samples)
SG_PAYLOAD(sg_tare, SG_TARE_FIELDS, SG_NO_TAIL, SG_TARE_SIZE, SG_TARE_MAX_SIZE)

// GET_CALIBRATION (host_to_device): ACK (value = record CRC), then CALIBRATION.
#define SG_GET_CALIBRATION_FIELDS(X)
SG_PAYLOAD(sg_get_calibration, SG_GET_CALIBRATION_FIELDS, SG_NO_TAIL, SG_GET_CALIBRATION_SIZE, SG_GET_CALIBRATION_MAX_SIZE)

// SET_CALIBRATION (host_to_device): Write, read back and verify the record in EEPROM; ACK with value = new record CRC.
#define SG_SET_CALIBRATION_FIELDS(X) X(u8, model) X(u16, tare_counts) X(f32, c0) X(f32, c1) X(f32, c2) X(f32, c3) X(u32, sensor_id) X(u32, created_unix)
SG_PAYLOAD(sg_set_calibration, SG_SET_CALIBRATION_FIELDS, SG_NO_TAIL, SG_SET_CALIBRATION_SIZE, SG_SET_CALIBRATION_MAX_SIZE)

// RESET_COUNTERS (host_to_device): Zero every STATUS counter except uptime; ACK (value 0).
#define SG_RESET_COUNTERS_FIELDS(X)
SG_PAYLOAD(sg_reset_counters, SG_RESET_COUNTERS_FIELDS, SG_NO_TAIL, SG_RESET_COUNTERS_SIZE, SG_RESET_COUNTERS_MAX_SIZE)

// CLEAR_CALIBRATION (host_to_device): Erase the calibration record; the board reports itself uncalibrated. ACK (value 0).
#define SG_CLEAR_CALIBRATION_FIELDS(X)
SG_PAYLOAD(sg_clear_calibration, SG_CLEAR_CALIBRATION_FIELDS, SG_NO_TAIL, SG_CLEAR_CALIBRATION_SIZE, SG_CLEAR_CALIBRATION_MAX_SIZE)

// EEPROM record calibration_record.
#define SG_CALIBRATION_RECORD_FIELDS(X) SG_SET_CALIBRATION_FIELDS(X)
SG_PAYLOAD(sg_calibration_record, SG_CALIBRATION_RECORD_FIELDS, SG_NO_TAIL, SG_CALIBRATION_RECORD_FIELDS_SIZE, SG_CALIBRATION_RECORD_FIELDS_SIZE)

// EEPROM record settings_record.
#define SG_SETTINGS_RECORD_FIELDS(X) X(u16, rate_hz) X(u8, stream_at_boot)
SG_PAYLOAD(sg_settings_record, SG_SETTINGS_RECORD_FIELDS, SG_NO_TAIL, SG_SETTINGS_RECORD_FIELDS_SIZE, SG_SETTINGS_RECORD_FIELDS_SIZE)
