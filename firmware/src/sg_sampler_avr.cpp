#include "sg_sampler_avr.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "board.h"
#include "sg_glue.h"

namespace {
bool s_running;

// Clock state, ADC ISR only.
sg_clock_t s_clock;
uint32_t s_period_cycles;
// A rate change in flight: loop() -> Timer1 ISR (s_pending_*) -> ADC ISR (s_switch_*).
volatile bool s_pending;
uint16_t s_pending_ocr;
uint8_t s_pending_cs;
uint32_t s_pending_period;
volatile bool s_switch;
uint32_t s_switch_period;
}  // namespace

void sg_sampler_avr_init(sg_device_t* device) {
    (void)device;  // the ISRs use g_sg_device (sg_glue.h)
    sg_clock_init(&s_clock);
    ADMUX = _BV(REFS0) | SG_ADC_CHANNEL;  // AVcc reference, ADC0
#ifdef ADCSRB
    ADCSRB = 0;  // free-running/auto-trigger off; on the 2560 this also clears MUX5
#endif
#ifdef DIDR0
    DIDR0 = _BV(ADC0D);  // no digital input buffer on the analog pin
#endif
    ADCSRA = _BV(ADEN) | SG_ADC_PRESCALER_BITS;
    // The first conversion after enabling takes 25 ADC clocks; run it now, so every timed
    // conversion is a 13-clock one and fits the period. Boot only.
    ADCSRA |= _BV(ADSC);
    while (ADCSRA & _BV(ADSC)) {
    }
    ADCSRA |= _BV(ADIF) | _BV(ADIE);
}

void sg_sampler_avr_set_rate(const sg_sampler_config_t* config) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (!s_running) {
            s_running = true;
            s_period_cycles = config->period_cycles;
            TCCR1A = 0;  // undo the Arduino core's PWM setup
            TCCR1B = 0;
            TCNT1 = 0;
            OCR1A = config->ocr;
            TIFR1 = _BV(OCF1A);
            TIMSK1 = _BV(OCIE1A);
            TCCR1B = _BV(WGM12) | config->clock_select;  // CTC on OCR1A; starts counting
        } else {
            s_pending_ocr = config->ocr;
            s_pending_cs = config->clock_select;
            s_pending_period = config->period_cycles;
            s_pending = true;
        }
    }
}

// Timing budget: 45 cycles (2.8 us) per call without a rate change, once per sample; 200 us
// period at 5 kHz. Measured in simavr: per-PC cycle profile of the uno build, 1 s at 1 kHz
// (44,910 cycles / 999 calls), plus 4 for the interrupt response simavr does not charge.
// Starts one conversion. It also applies a pending rate change, because only at the compare
// instant does the new period start exactly (TCNT1 has just restarted from 0, and OCR1A is not
// double-buffered in CTC mode), which keeps t_us on the schedule across SET_RATE.
ISR(TIMER1_COMPA_vect) {
    ADCSRA |= _BV(ADSC);
    if (s_pending) {
        OCR1A = s_pending_ocr;
        TCCR1B = _BV(WGM12) | s_pending_cs;
        s_switch_period = s_pending_period;
        s_switch = true;
        s_pending = false;
    }
}

// Timing budget: 193 cycles (12 us) per call, once per sample; 200 us period at 5 kHz.
// Measured in simavr as above (192,614 cycles / 999 calls), +4 for the interrupt response.
// Most of it is the 32-bit clock arithmetic and saving the registers it needs.
// Stamps the conversion with its scheduled instant and hands it to loop(). The conversion was
// started at the end of an interval of the old period, so the switch happens after stamping.
ISR(ADC_vect) {
    sg_sample_t sample;
    sample.counts = ADC;
    sample.t_us = sg_clock_advance(&s_clock, s_period_cycles);
    if (s_switch) {
        s_period_cycles = s_switch_period;
        s_switch = false;
    }
    g_sg_device.samples.push(sample);  // a full ring counts an overrun
    sg_device_wake(&g_sg_device);
}
