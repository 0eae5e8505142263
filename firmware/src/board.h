// The one map header: everything that differs between the supported MCUs and boards.
// Options (SG_BAUD, SG_UNLOCK_RATE) live in core/sg_config.h.
#pragma once
#include <avr/io.h>

#include "../core/sg_config.h"

#if defined(__AVR_ATmega328P__)
// Uno and Nano: one USART, whose vectors carry no number.
#define SG_UART_RX_vect USART_RX_vect
#define SG_UART_UDRE_vect USART_UDRE_vect
#elif defined(__AVR_ATmega2560__)
// Mega: USART0 is the one wired to the USB bridge; its vectors are numbered.
#define SG_UART_RX_vect USART0_RX_vect
#define SG_UART_UDRE_vect USART0_UDRE_vect
#else
#error "unsupported MCU: stiffgrip supports ATmega328P (uno, nano) and ATmega2560 (mega2560)"
#endif

#if defined(ARDUINO_AVR_UNO)
#define SG_BOARD_ID SG_BOARD_UNO
#elif defined(ARDUINO_AVR_NANO)
#define SG_BOARD_ID SG_BOARD_NANO
#elif defined(ARDUINO_AVR_MEGA2560)
#define SG_BOARD_ID SG_BOARD_MEGA2560
#else
#error "unknown board: define ARDUINO_AVR_UNO, ARDUINO_AVR_NANO or ARDUINO_AVR_MEGA2560"
#endif

#if defined(ARDUINO_AVR_MEGA2560) && !defined(__AVR_ATmega2560__)
#error "ARDUINO_AVR_MEGA2560 needs -mmcu=atmega2560"
#endif
#if (defined(ARDUINO_AVR_UNO) || defined(ARDUINO_AVR_NANO)) && !defined(__AVR_ATmega328P__)
#error "uno/nano need -mmcu=atmega328p"
#endif

// The FlexiForce's RC filter output is on A0 (ADC0) on every supported board; AVcc reference.
#define SG_ADC_CHANNEL 0

// ADC clock. 16 MHz / 128 = 125 kHz keeps full 10-bit accuracy, and its 13-clock conversion
// (104 us) fits the 200 us period at 5 kHz. The benchmark ceiling of 10 kHz (100 us) needs
// /64 (52 us), at slightly reduced accuracy; only SG_UNLOCK_RATE builds use it.
#ifdef SG_UNLOCK_RATE
#define SG_ADC_PRESCALER_BITS (_BV(ADPS2) | _BV(ADPS1))
#define SG_ADC_PRESCALER 64ul
#else
#define SG_ADC_PRESCALER_BITS (_BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0))
#define SG_ADC_PRESCALER 128ul
#endif
#if 13ul * SG_ADC_PRESCALER >= F_CPU / SG_MAX_RATE_HZ
#error "an ADC conversion does not fit into the shortest sample period"
#endif

// UART in double-speed mode (U2X): the divisor that gets 115200 within 2.1% at 16 MHz and makes
// 250k/500k/1M exact.
#define SG_UBRR (((F_CPU / 8ul) + (SG_BAUD / 2ul)) / SG_BAUD - 1ul)
#define SG_BAUD_ACTUAL (F_CPU / (8ul * (SG_UBRR + 1ul)))
#if SG_UBRR > 4095ul
#error "SG_BAUD is too low for the UART divisor"
#endif
#if (SG_BAUD_ACTUAL > SG_BAUD ? SG_BAUD_ACTUAL - SG_BAUD : SG_BAUD - SG_BAUD_ACTUAL) * 1000ul > SG_BAUD * 25ul
#error "SG_BAUD cannot be generated within 2.5% at this F_CPU"
#endif

