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
sg_clock_step_t s_step;  // the period in force, split once in loop() context
// A rate change in flight: loop() -> Timer1 ISR (s_pending_*) -> ADC ISR (s_switch_*).
volatile bool s_pending;
uint16_t s_pending_ocr;
uint8_t s_pending_cs;
sg_clock_step_t s_pending_step;
volatile bool s_switch;
sg_clock_step_t s_switch_step;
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
    const sg_clock_step_t step = sg_clock_step(config->period_cycles);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (!s_running) {
            s_running = true;
            s_step = step;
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
            s_pending_step = step;
            s_pending = true;
        }
    }
}

// Timing budget: 45 cycles (2.8 us) per call without a rate change, once per sample; 200 us
// period at 5 kHz. Measured in simavr: per-PC cycle profile of the uno build, 1 s at 4 kHz
// calibrated (179,775 cycles / 3,995 calls), plus 4 for the interrupt response simavr does not
// charge.
// Starts one conversion. It also applies a pending rate change, because only at the compare
// instant does the new period start exactly (TCNT1 has just restarted from 0, and OCR1A is not
// double-buffered in CTC mode), which keeps t_us on the schedule across SET_RATE.
ISR(TIMER1_COMPA_vect) {
    ADCSRA |= _BV(ADSC);
    if (s_pending) {
        OCR1A = s_pending_ocr;
        TCCR1B = _BV(WGM12) | s_pending_cs;
        // Field by field: a struct copy becomes a loop over X and Z, and the registers it needs
        // are saved on every call, not only on a rate change.
        s_switch_step.us = s_pending_step.us;
        s_switch_step.cycles = s_pending_step.cycles;
        s_switch = true;
        s_pending = false;
    }
}

// Timing budget: 148 cycles (9.3 us) per call, once per sample; 200 us period at 5 kHz.
// Measured in simavr as above (591,260 cycles / 3,995 calls), +4 for the interrupt response.
// It was 193 while it divided the period by 16 on every call; the period is now split into
// whole microseconds and leftover cycles once, in sg_sampler_avr_set_rate (sg_clock_step).
// Most of what is left is the 32-bit t_us update and the registers it needs.
// Stamps the conversion with its scheduled instant and hands it to loop(). The conversion was
// started at the end of an interval of the old period, so the switch happens after stamping.
ISR(ADC_vect) {
    sg_sample_t sample;
    sample.counts = ADC;
    sample.t_us = sg_clock_step_by(&s_clock, &s_step);
    if (s_switch) {
        s_step = s_switch_step;  // a copy loop over X and Z, which this ISR saves anyway
        s_switch = false;
    }
    g_sg_device.samples.push(sample);  // a full ring counts an overrun
    sg_device_wake(&g_sg_device);
}
