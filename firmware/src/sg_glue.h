// The one device instance, defined in main.cpp. The ISRs name it directly instead of going
// through a pointer: its rings then sit at link-time addresses (lds/sts), which keeps avr-gcc
// from computing field addresses at run time and saving a dozen registers for it (the RX ISR
// went from ~70 to ~40 cycles, and at 1 Mbaud a byte arrives every 160).
#pragma once
#include "../core/sg_device.h"

extern sg_device_t g_sg_device;
