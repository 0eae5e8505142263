// Timer1 + ADC0 sampler: the two ISRs that produce (t_us, counts) for the device's sample ring.
#pragma once
#include "../core/sg_device.h"

void sg_sampler_avr_init(sg_device_t* device);
// First call starts Timer1; later calls switch period at the next compare (see the ISR).
void sg_sampler_avr_set_rate(const sg_sampler_config_t* config);
