#include "sg_settings.h"

#include <string.h>

#include "sg_calib.h"
#include "sg_crc.h"
#include "sg_device.h"

namespace {

const sg_settings_record_t kDefaultSettings = {SG_BOOT_RATE_HZ, 1};

// The version byte and the CRC around fields already encoded at image[1..]; returns the CRC.
uint16_t seal_image(uint8_t* image, uint8_t version, uint8_t fields_size) {
    image[0] = version;
    const uint16_t crc = sg_crc16(image, 1u + fields_size);
    sg_put_u16(image + 1 + fields_size, crc);
    return crc;
}

// True when the image has this version and its CRC matches; the stored CRC goes to *crc.
bool image_intact(const uint8_t* image, uint8_t version, uint8_t fields_size, uint16_t* crc) {
    if (image[0] != version) return false;
    *crc = sg_get_u16(image + 1 + fields_size);
    return sg_crc16(image, 1u + fields_size) == *crc;
}

// ------------------------------------------------------------------ calibration in force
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

// ------------------------------------------------------------------ jobs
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
        sg_tx_nack(d, job->command, job->command_seq, SG_RESULT_EEPROM_VERIFY_FAILED);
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
        sg_tx_ack(d, job->command, job->command_seq, job->ack_value);
    }
    job->kind = SG_JOB_NONE;
}

void read_image(const sg_device_hw_t* hw, uint16_t address, uint8_t length, uint8_t* image) {
    for (uint8_t i = 0; i < length; ++i) image[i] = hw->eeprom_read(hw->context, (uint16_t)(address + i));
}

}  // namespace

uint16_t sg_calibration_record_image(const sg_calibration_record_t* record, uint8_t* image) {
    sg_calibration_record_encode(record, image + 1);
    return seal_image(image, SG_CALIBRATION_RECORD_VERSION, SG_CALIBRATION_RECORD_FIELDS_SIZE);
}

bool sg_calibration_record_parse(const uint8_t* image, sg_calibration_record_t* record,
                                 uint16_t* crc) {
    uint16_t stored = 0;
    if (!image_intact(image, SG_CALIBRATION_RECORD_VERSION, SG_CALIBRATION_RECORD_FIELDS_SIZE, &stored)) {
        return false;
    }
    sg_calibration_record_decode(image + 1, SG_CALIBRATION_RECORD_FIELDS_SIZE, record);
    *crc = stored;
    return true;
}

uint16_t sg_settings_record_image(const sg_settings_record_t* record, uint8_t* image) {
    sg_settings_record_encode(record, image + 1);
    return seal_image(image, SG_SETTINGS_RECORD_VERSION, SG_SETTINGS_RECORD_FIELDS_SIZE);
}

bool sg_settings_record_parse(const uint8_t* image, sg_settings_record_t* record) {
    uint16_t stored = 0;
    if (!image_intact(image, SG_SETTINGS_RECORD_VERSION, SG_SETTINGS_RECORD_FIELDS_SIZE, &stored)) {
        return false;
    }
    sg_settings_record_decode(image + 1, SG_SETTINGS_RECORD_FIELDS_SIZE, record);
    return true;
}

void sg_settings_load(sg_device_t* d) {
    uint8_t image[SG_CALIBRATION_RECORD_SIZE];
    read_image(d->hw, SG_CALIBRATION_RECORD_ADDRESS, SG_CALIBRATION_RECORD_SIZE, image);
    sg_calibration_record_t record;
    uint16_t crc = 0;
    // A record that passes its CRC but could not have been accepted by SET_CALIBRATION (model
    // none, NaN) is treated as no calibration rather than producing garbage forces.
    if (sg_calibration_record_parse(image, &record, &crc) && sg_calib_usable(&record)) {
        set_calibration(d, &record, crc);
    } else {
        invalidate_calibration(d);
    }
    read_image(d->hw, SG_SETTINGS_RECORD_ADDRESS, SG_SETTINGS_RECORD_SIZE, image);
    sg_settings_record_t settings;
    if (sg_settings_record_parse(image, &settings) && sg_sampler_rate_allowed(settings.rate_hz) &&
        settings.stream_at_boot <= 1) {
        d->boot_settings = settings;
    } else {
        d->boot_settings = kDefaultSettings;
    }
}

bool sg_settings_job_running(const sg_device_t* d) { return d->job.kind != SG_JOB_NONE; }

// Unchanged bytes are skipped (EEPROM wear, time).
bool sg_settings_step_job(sg_device_t* d) {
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

void sg_settings_save_settings(sg_device_t* d, uint8_t command, uint8_t seq, uint32_t ack_value) {
    sg_settings_record_image(&d->boot_settings, d->job.image);
    start_job(d, SG_JOB_SETTINGS, SG_SETTINGS_RECORD_ADDRESS, SG_SETTINGS_RECORD_SIZE, command, seq,
              ack_value);
}

void sg_settings_save_calibration(sg_device_t* d, sg_eeprom_job_kind_t kind, uint8_t command,
                                  uint8_t seq) {
    const uint16_t crc = sg_calibration_record_image(&d->job_record, d->job.image);
    start_job(d, kind, SG_CALIBRATION_RECORD_ADDRESS, SG_CALIBRATION_RECORD_SIZE, command, seq, crc);
}

void sg_settings_clear_calibration(sg_device_t* d, uint8_t command, uint8_t seq) {
    // Stop using the old record at once: if the erase fails half-way, the EEPROM copy fails its
    // CRC at the next boot anyway.
    invalidate_calibration(d);
    memset(d->job.image, 0xFF, SG_CALIBRATION_RECORD_SIZE);
    start_job(d, SG_JOB_CLEAR_CALIBRATION, SG_CALIBRATION_RECORD_ADDRESS, SG_CALIBRATION_RECORD_SIZE,
              command, seq, 0);
}
