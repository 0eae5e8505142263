// Interrupt-driven USART0 (not HardwareSerial: its 64-byte rings drop bytes silently and it
// cannot tell the caller how much room is left).
#pragma once
#include <stdint.h>

#include "../core/sg_device.h"

// RX bytes go into device->rx; overruns in the USART itself count as ring overflows.
void sg_uart_init(sg_device_t* device);
uint16_t sg_uart_tx_free(void);
void sg_uart_put(uint8_t byte);  // only after sg_uart_tx_free() said there is room
// The TX ring itself, for sg_device_set_tx_ring: the device encodes frames straight into it and
// then calls sg_uart_kick, which switches the UDRE interrupt on.
sg_tx_ring_t* sg_uart_tx_ring(void);
void sg_uart_kick(void);
