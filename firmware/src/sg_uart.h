// Interrupt-driven USART0 (not HardwareSerial: its 64-byte rings drop bytes silently and it
// cannot tell the caller how much room is left).
#pragma once
#include <stdint.h>

#include "../core/sg_device.h"

// RX bytes go into device->rx; overruns in the USART itself count as ring overflows.
void sg_uart_init(sg_device_t* device);
uint16_t sg_uart_tx_free(void);
void sg_uart_put(uint8_t byte);  // only after sg_uart_tx_free() said there is room
// A whole frame in one go (one head update, one UDRIE write); only after sg_uart_tx_free().
void sg_uart_write(const uint8_t* data, uint8_t length);
