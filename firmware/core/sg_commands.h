// What the board does with what it receives, as grbl's protocol and gcode files split it: the
// frame decoder's verdicts become NACKs, good frames run their command, and TARE goes on over
// the samples that follow it.
#pragma once
#include <stdint.h>

struct sg_device_t;

// A TARE in progress: the mean of the next `target` conversions becomes tare_counts.
struct sg_tare_state_t {
    bool active;
    uint8_t target;
    uint8_t taken;
    uint32_t sum;
    uint8_t command_seq;
};

// Feeds one received byte through the frame decoder and handles the frame it completes, if any.
// sg_device_poll appends plain frame bytes itself and calls this for the rest.
void sg_commands_handle_byte(sg_device_t* device, uint8_t byte);

// One conversion for a running TARE (device->tare.active); the last one starts the EEPROM job.
void sg_commands_tare_sample(sg_device_t* device, uint16_t counts);
