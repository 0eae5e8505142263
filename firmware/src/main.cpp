// stiffgrip force board: Arduino glue around the portable device logic in firmware/core.
// setup() wires the hardware to sg_device; loop() runs one sg_device_poll pass and sleeps in
// idle mode when there was nothing to do (simavr counts the busy cycles for the benchmark).
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>

#include "../core/sg_device.h"
#include "board.h"
#include "sg_sampler_avr.h"
#include "sg_uart.h"

namespace {
sg_device_t g_device;

uint16_t hw_tx_free(void*) { return sg_uart_tx_free(); }
void hw_tx_put(void*, uint8_t byte) { sg_uart_put(byte); }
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
    sg_device_init(&g_device, &kHardware, SG_BOARD_ID, reset_cause);
    sg_uart_init(&g_device);
    sg_sampler_avr_init(&g_device);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    sg_device_start(&g_device);
}

void loop() {
    if (sg_device_poll(&g_device)) return;
    // Sleep only if no ISR queued work since the poll. `sei` delays interrupts by one
    // instruction, so sei+sleep cannot lose a wake-up; any interrupt (Timer0 tick, Timer1, ADC,
    // UART) ends the sleep. This is sleep_mode() split around that check.
    cli();
    if (g_device.samples.count() == 0 && g_device.rx.count() == 0) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}
