#include "sg_uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"
#include "sg_glue.h"

namespace {
sg_tx_ring_t s_tx;  // the device's frames are encoded straight into it (sg_tx_queue.h)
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

sg_tx_ring_t* sg_uart_tx_ring(void) { return &s_tx; }

void sg_uart_kick(void) { UCSR0B |= _BV(UDRIE0); }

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

// Timing budget: 40 cycles per byte sent, 34 when the ring is found empty and the interrupt
// switched off (once per frame, when the ring runs dry between frames), +3 for the vector's jmp
// and +4 for the interrupt response simavr does not charge; 160 cycles per byte at 1 Mbaud.
// Per FORCE_SAMPLE (16 bytes): 675 cycles in simavr, ~790 on the part, of the 3,200 a sample
// has at 5 kHz (it was 913 in C). Counted instruction by instruction below and measured in
// simavr: per-PC cycle profile of the uno build, 1 s at 4 kHz calibrated (2,699,400 cycles,
// 3,995 frames).
//
// Written out in assembly because it runs 80,000 times a second at 5 kHz, and avr-gcc 5.4 wraps
// even this C body in 7 saved registers (r0, r1 and SREG among them: 57 cycles a call):
//     uint8_t byte;
//     if (s_tx.pop(&byte)) UDR0 = byte; else UCSR0B &= ~_BV(UDRIE0);
// Here the body touches r24, r30, r31 and SREG only. It reads the indices as s_tx.pop does
// (the head once, then the slot, then the new tail) and is the ring's only consumer.
static_assert(sizeof(s_tx.items) == 256, "the index wraps by 8-bit overflow below");
ISR(SG_UART_UDRE_vect, ISR_NAKED) {
    __asm__ __volatile__(
        "push r24\n\t"             // 2
        "in   r24, __SREG__\n\t"   // 1
        "push r24\n\t"             // 2
        "push r30\n\t"             // 2
        "push r31\n\t"             // 2
        "lds  r30, %[tail]\n\t"    // 2  t = tail
        "lds  r24, %[head]\n\t"    // 2
        "cp   r30, r24\n\t"        // 1
        "breq 1f\n\t"              // 1  (2 when empty)
        "ldi  r31, 0\n\t"          // 1  Z = &items[t]
        "subi r30, lo8(-(%[items]))\n\t"  // 1
        "sbci r31, hi8(-(%[items]))\n\t"  // 1
        "ld   r24, Z\n\t"          // 2
        "sts  %[udr], r24\n\t"     // 2  the byte goes out
        "subi r30, lo8(%[items] - 1)\n\t"  // 1  t + 1, modulo 256 (the low byte only)
        "sts  %[tail], r30\n\t"    // 2  the slot is handed back after it was read
        "rjmp 2f\n\t"              // 2
        "1:\n\t"
        "lds  r24, %[ucsrb]\n\t"   // the ring ran dry: switch the interrupt off
        "andi r24, %[no_udrie]\n\t"
        "sts  %[ucsrb], r24\n\t"
        "2:\n\t"
        "pop  r31\n\t"             // 2
        "pop  r30\n\t"             // 2
        "pop  r24\n\t"             // 2
        "out  __SREG__, r24\n\t"   // 1
        "pop  r24\n\t"             // 2
        "reti\n\t"                 // 4
        :
        : [tail] "i"(&s_tx.tail), [head] "i"(&s_tx.head), [items] "i"(&s_tx.items[0]),
          [udr] "i"(&UDR0), [ucsrb] "i"(&UCSR0B), [no_udrie] "n"(0xFF ^ _BV(UDRIE0)));
}
