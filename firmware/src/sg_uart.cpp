#include "sg_uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"
#include "sg_glue.h"

namespace {
sg_ring<uint8_t, SG_TX_RING_SIZE> s_tx;
}  // namespace

void sg_uart_init(sg_device_t* device) {
    (void)device;  // the ISRs use g_sg_device (sg_glue.h)
    s_tx.init();
    // U2X before the divisor: the real USART reads U2X live, but simavr 1.6 works out the frame
    // time when UBRR0L is written, so the other order made the simulated link run at half the
    // baud (352 cycles a byte at 1 Mbaud: 2840 FORCE_SAMPLE frames/s) and the runner could not
    // correct it. Arduino's HardwareSerial::begin uses this order too.
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(SG_UBRR >> 8);
    UBRR0L = (uint8_t)SG_UBRR;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint16_t sg_uart_tx_free(void) { return s_tx.free_slots(); }

void sg_uart_put(uint8_t byte) {
    s_tx.push(byte);
    // The UDRE interrupt switches itself off when the ring runs dry; turn it back on.
    UCSR0B |= _BV(UDRIE0);
}

void sg_uart_write(const uint8_t* data, uint8_t length) {
    s_tx.push_block(data, length);
    UCSR0B |= _BV(UDRIE0);
}

// Timing budget: 66 cycles per byte on average, of the 160 a byte takes at 1 Mbaud (it must
// finish well within that, or the USART overruns while loop() also has to keep up). Measured
// in simavr: per-PC cycle profile of the uno build fed a 252-byte PING back to back at 1 Mbaud
// (328,836 cycles / 5,000 bytes), +4 for the interrupt response simavr does not charge.
ISR(SG_UART_RX_vect) {
    const uint8_t status = UCSR0A;
    const uint8_t byte = UDR0;
    // A data overrun means the USART itself lost a byte: count it like a full ring.
    if (status & _BV(DOR0)) g_sg_device.rx.overflows = (uint8_t)(g_sg_device.rx.overflows + 1u);
    g_sg_device.rx.push(byte);
    sg_device_wake(&g_sg_device);
}

// Timing budget: 54 cycles per call on average (a byte sent, or the ring found empty and the
// interrupt switched off), 16-17 calls per FORCE_SAMPLE; 160 cycles per byte at 1 Mbaud.
// Measured in simavr as above, 1 s at 1 kHz: 920,713 cycles / ~17,180 calls (16,179 bytes),
// +4 for the interrupt response. At 5 kHz this is ~870 of the 3200 cycles per sample.
ISR(SG_UART_UDRE_vect) {
    uint8_t byte;
    if (s_tx.pop(&byte)) {
        UDR0 = byte;
    } else {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
    }
}
