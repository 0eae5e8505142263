// Sample-rate arithmetic shared by the Timer1 glue and the host harness (PROTOCOL.md section 3,
// "The sampler and the MCU clock").
#pragma once
#include <stdint.h>

#include "sg_config.h"

struct sg_sampler_config_t {
    uint32_t period_cycles;  // p * floor(F_CPU / rate / p)
    uint16_t prescaler;      // one of the spec's SG_TIMER1_PRESCALERS
    uint8_t clock_select;    // Timer1 CS1[2:0] bits for that prescaler
    uint16_t ocr;            // OCR1A = period_cycles / p - 1 (CTC counts 0..OCR1A)
};

// Fills cfg for rate_hz (> 0) by the spec's period rule ([sampler] in protocol/messages.toml;
// stiffgrip.protocol.timer1_setting is the same rule in Python): the first prescaler p whose
// floor(floor(F_CPU / rate_hz) / p) ticks fit Timer1. False when none does (never for >= 1 Hz).
bool sg_sampler_configure(uint16_t rate_hz, sg_sampler_config_t* cfg);

// The rates SET_RATE and the boot settings may set: the spec's minimum to this build's ceiling.
static inline bool sg_sampler_rate_allowed(uint16_t rate_hz) {
    return rate_hz >= SG_MIN_RATE_HZ && rate_hz <= SG_MAX_RATE_HZ;
}

// round(16e9 / period_cycles): the rate actually set, in millihertz (the SET_RATE ACK value).
uint32_t sg_sampler_millihertz(uint32_t period_cycles);

// The integer cycle accumulator behind t_us: each sample advances the clock by period_cycles
// and t_us by the whole microseconds in it, carrying the remainder, so 1 kHz gives exactly
// 1000 us steps and non-integer periods do not drift.
struct sg_clock_t {
    uint32_t t_us;
    uint8_t cycle_remainder;  // < SG_CYCLES_PER_US
};

static inline void sg_clock_init(sg_clock_t* clock) {
    clock->t_us = 0;
    clock->cycle_remainder = 0;
}
// A period split once into whole microseconds and leftover cycles, so the per-sample step is
// an add and a carry instead of a 32-bit division (the ADC ISR runs it every sample).
struct sg_clock_step_t {
    uint32_t us;         // period_cycles / SG_CYCLES_PER_US
    uint8_t cycles;      // period_cycles % SG_CYCLES_PER_US
};

static inline sg_clock_step_t sg_clock_step(uint32_t period_cycles) {
    return sg_clock_step_t{(uint32_t)(period_cycles / SG_CYCLES_PER_US),
                           (uint8_t)(period_cycles % SG_CYCLES_PER_US)};
}
// Exactly sg_clock_advance(clock, step.us * 16 + step.cycles): both remainders are below 16,
// so their sum carries at most one microsecond.
static inline uint32_t sg_clock_step_by(sg_clock_t* clock, const sg_clock_step_t* step) {
    uint8_t cycles = (uint8_t)(clock->cycle_remainder + step->cycles);
    uint32_t t_us = clock->t_us + step->us;
    if (cycles >= SG_CYCLES_PER_US) {  // a compare, not a shift: avr-gcc loops over shifts
        cycles = (uint8_t)(cycles - SG_CYCLES_PER_US);
        ++t_us;
    }
    clock->t_us = t_us;
    clock->cycle_remainder = cycles;
    return t_us;
}
static inline uint32_t sg_clock_advance(sg_clock_t* clock, uint32_t period_cycles) {
    const sg_clock_step_t step = sg_clock_step(period_cycles);
    return sg_clock_step_by(clock, &step);
}
