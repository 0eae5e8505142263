// stiffgrip force board: Arduino glue around the portable device logic in firmware/core.
// setup() wires the hardware to sg_device; loop() runs one sg_device_poll pass, then sleeps in
// idle mode until there is something to do (simavr counts the busy cycles for the benchmark).
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>

#include "../core/sg_device.h"
#include "board.h"
#include "sg_glue.h"
#include "sg_sampler_avr.h"
#include "sg_uart.h"

sg_device_t g_sg_device;

// The Arduino core's millisecond count (wiring.c), updated by the Timer0 overflow interrupt. The
// sleep check reads its low half directly, with interrupts already off: millis() would save and
// restore SREG around a 4-byte read, on every one of the ~16 wake-ups per sample.
extern volatile unsigned long timer0_millis;
static inline uint16_t millis_low_with_interrupts_off() {
    const volatile uint8_t* bytes = reinterpret_cast<const volatile uint8_t*>(&timer0_millis);
    return (uint16_t)(bytes[0] | (bytes[1] << 8));  // AVR is little-endian
}

namespace {

uint16_t hw_tx_free(void*) { return sg_uart_tx_free(); }
void hw_tx_put(void*, uint8_t byte) { sg_uart_put(byte); }
void hw_tx_kick(void*) { sg_uart_kick(); }
uint32_t hw_millis(void*) { return millis(); }
bool hw_eeprom_ready(void*) { return eeprom_is_ready(); }
uint8_t hw_eeprom_read(void*, uint16_t address) {
    return eeprom_read_byte(reinterpret_cast<const uint8_t*>(address));
}
// Called only when eeprom_is_ready(), so avr-libc's wait for the previous write is a no-op and
// this returns as soon as the write has started.
void hw_eeprom_write(void*, uint16_t address, uint8_t value) {
    eeprom_write_byte(reinterpret_cast<uint8_t*>(address), value);
}
void hw_set_rate(void*, const sg_sampler_config_t* config) { sg_sampler_avr_set_rate(config); }

const sg_device_hw_t kHardware = {
    nullptr, hw_tx_free, hw_tx_put, hw_millis, hw_eeprom_ready, hw_eeprom_read, hw_eeprom_write,
    hw_set_rate,
};
}  // namespace

void setup() {
    // Bootloaders may already have cleared MCUSR; then the cause reads 0 (unknown).
    const uint8_t reset_cause = MCUSR & 0x0F;
    MCUSR = 0;
    sg_device_init(&g_sg_device, &kHardware, SG_BOARD_ID, reset_cause);
    sg_uart_init(&g_sg_device);
    sg_device_set_tx_ring(&g_sg_device, sg_uart_tx_ring(), hw_tx_kick);
    sg_sampler_avr_init(&g_sg_device);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    sg_device_start(&g_sg_device);
}

void loop() {
    sg_device_poll(&g_sg_device);
    // Sleep until an interrupt leaves work behind. Most wake-ups (16 UDRE interrupts per sample,
    // the Timer1 compare, the millis tick) leave none, so they only pay for this check, not for
    // a poll pass. The check runs with interrupts off, and `sei` delays interrupts by one
    // instruction, so sei+sleep cannot lose a wake-up. This is sleep_mode() split around it.
    for (;;) {
        cli();
        if (sg_device_has_work(&g_sg_device, millis_low_with_interrupts_off())) break;
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}
