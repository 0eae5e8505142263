#include "sg_sampler.h"

static_assert(SG_F_CPU_HZ == F_CPU, "the spec's f_cpu_hz is the clock this build is for");

bool sg_sampler_configure(uint16_t rate_hz, sg_sampler_config_t* cfg) {
    static const uint16_t kPrescalers[SG_TIMER1_PRESCALER_COUNT] = {SG_TIMER1_PRESCALERS};
    if (rate_hz == 0) return false;
    const uint32_t cycles = F_CPU / rate_hz;
    for (uint8_t i = 0; i < SG_TIMER1_PRESCALER_COUNT; ++i) {
        const uint32_t ticks = cycles / kPrescalers[i];
        if (ticks <= SG_TIMER1_MAX_COUNT) {
            cfg->prescaler = kPrescalers[i];
            // The spec lists the prescalers in the ATmega's order: CS1 = 1..5 selects them.
            cfg->clock_select = (uint8_t)(i + 1u);
            cfg->period_cycles = ticks * kPrescalers[i];
            cfg->ocr = (uint16_t)(ticks - 1u);
            return true;
        }
    }
    return false;
}

uint32_t sg_sampler_millihertz(uint32_t period_cycles) {
    // 16e9 does not fit 32 bits; split F_CPU * 1000 / period into quotient and remainder.
    // remainder * 1000 < period * 1000 <= 1.6e9 for rates >= 10 Hz, so nothing overflows, and
    // AVR does not pull in 64-bit division for it.
    const uint32_t quotient = F_CPU / period_cycles;
    const uint32_t remainder = F_CPU % period_cycles;
    return quotient * 1000ul + (remainder * 1000ul + period_cycles / 2u) / period_cycles;
}
