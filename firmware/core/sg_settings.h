// What the board keeps in EEPROM, as grbl's settings file does it: the calibration and settings
// records (PROTOCOL.md section 3), read once at boot and rewritten by commands through a job that
// writes one byte per loop pass and reads the record back before it counts.
#pragma once
#include <stdint.h>

#include "protocol_generated.h"

struct sg_device_t;

// EEPROM images: version byte, packed fields, crc16 (little-endian) over both. `image` holds the
// record's _SIZE bytes. An image function returns the image's CRC; a parse function returns
// false (record untouched) on a wrong version or CRC.
uint16_t sg_calibration_record_image(const sg_calibration_record_t* record, uint8_t* image);
bool sg_calibration_record_parse(const uint8_t* image, sg_calibration_record_t* record,
                                 uint16_t* crc);
uint16_t sg_settings_record_image(const sg_settings_record_t* record, uint8_t* image);
bool sg_settings_record_parse(const uint8_t* image, sg_settings_record_t* record);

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

// Boot: puts the stored calibration in force (or none) and reads the boot settings (or defaults).
void sg_settings_load(sg_device_t* device);

bool sg_settings_job_running(const sg_device_t* device);
// One step of the running job: starts at most one byte write, or verifies and finishes the job
// with its ACK (or a NACK eeprom_verify_failed). True when it did anything.
bool sg_settings_step_job(sg_device_t* device);

// The jobs a command starts; each ACKs `command`/`seq` when the record is verified. The caller
// has checked that no job is running.
// device->boot_settings, ACKed with `ack_value`.
void sg_settings_save_settings(sg_device_t* device, uint8_t command, uint8_t seq, uint32_t ack_value);
// device->job_record, put in force once verified; ACKed with its CRC (TARE: with tare_counts).
void sg_settings_save_calibration(sg_device_t* device, sg_eeprom_job_kind_t kind, uint8_t command,
                                  uint8_t seq);
// Stops using the calibration at once and erases its record; ACKed with 0.
void sg_settings_clear_calibration(sg_device_t* device, uint8_t command, uint8_t seq);
