#include "sg_uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"

namespace {
sg_ring<uint8_t, SG_TX_RING_SIZE> s_tx;
sg_device_t* s_device;
}  // namespace

void sg_uart_init(sg_device_t* device) {
    s_device = device;
    s_tx.init();
    UBRR0H = (uint8_t)(SG_UBRR >> 8);
    UBRR0L = (uint8_t)SG_UBRR;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint16_t sg_uart_tx_free(void) { return s_tx.free_slots(); }

void sg_uart_put(uint8_t byte) {
    s_tx.push(byte);
    // The UDRE interrupt switches itself off when the ring runs dry; turn it back on.
    UCSR0B |= _BV(UDRIE0);
}

// Timing budget: measured in simavr by bench/firmware_bench.py (cycles: TBD).
// Must finish within one byte time (160 cycles at 1 Mbaud) or the USART overruns.
ISR(SG_UART_RX_vect) {
    const uint8_t status = UCSR0A;
    const uint8_t byte = UDR0;
    // A data overrun means the USART itself lost a byte: count it like a full ring.
    if (status & _BV(DOR0)) s_device->rx.overflows = (uint8_t)(s_device->rx.overflows + 1u);
    s_device->rx.push(byte);
}

// Timing budget: measured in simavr by bench/firmware_bench.py (cycles: TBD).
ISR(SG_UART_UDRE_vect) {
    uint8_t byte;
    if (s_tx.pop(&byte)) {
        UDR0 = byte;
    } else {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
    }
}
