/*
 * probe.c: a tiny ATmega328P firmware for testing sg_simavr before the real firmware exists.
 *
 * UART0 at 1 Mbaud 8N1 (U2X, UBRR0 = 1; exact at 16 MHz), interrupt-driven both ways.
 * Timer1 CTC fires at 1 kHz and starts one ADC0 conversion (AVCC reference, prescaler 128);
 * the ADC interrupt keeps the last result. The CPU sleeps in idle mode between events.
 *
 * Received bytes 'a'..'z' are commands, every other byte is echoed back unchanged:
 *   h  banner again:          "PROBE v1 mcusr=<MCUSR at boot>\n"   (also sent at boot)
 *   a  last ADC0 result:      "A <counts> <conversions since boot>\n"
 *   i  EEPROM byte 0 += 1:    "I <new value>\n"
 *   r  EEPROM byte 0:         "R <value>\n"
 *   o  ring overflows:        "O <rx overflows> <tx overflows>\n"
 *   c  1 ms with interrupts off (to check the runner's isr_cycles), then "C\n"
 *   x  "X\n", drain, then cli(); sleep: ends the simulation
 */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <util/atomic.h>
#include <util/delay.h>
#include <stdint.h>

#define PROBE_RING 256u /* power of two, <= 256 (uint8_t indices) */

static volatile uint8_t rx_buf[PROBE_RING], tx_buf[PROBE_RING];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint16_t rx_overflows, tx_overflows;
static volatile uint16_t adc_last;
static volatile uint32_t adc_count;
static uint8_t boot_mcusr;

ISR(USART_RX_vect)
{
	uint8_t b = UDR0;
	uint8_t next = (uint8_t)((rx_head + 1) & (PROBE_RING - 1));
	if (next == rx_tail) {
		rx_overflows++;
		return;
	}
	rx_buf[rx_head] = b;
	rx_head = next;
}

ISR(USART_UDRE_vect)
{
	uint8_t t = tx_tail;
	if (t == tx_head) {
		UCSR0B &= (uint8_t)~(1 << UDRIE0); /* empty: switch myself off */
		return;
	}
	UDR0 = tx_buf[t];
	tx_tail = (uint8_t)((t + 1) & (PROBE_RING - 1));
}

ISR(TIMER1_COMPA_vect)
{
	ADCSRA |= (1 << ADSC); /* simavr 1.6 has no timer auto-trigger */
}

ISR(ADC_vect)
{
	adc_last = ADC;
	adc_count++;
}

static uint8_t tx_room(void)
{
	return (uint8_t)((tx_tail - tx_head - 1) & (PROBE_RING - 1));
}

static void tx_put(uint8_t b)
{
	uint8_t next = (uint8_t)((tx_head + 1) & (PROBE_RING - 1));
	while (next == tx_tail)
		; /* wait for the UDRE interrupt to make room */
	tx_buf[tx_head] = b;
	tx_head = next;
	UCSR0B |= (1 << UDRIE0);
}

static void tx_str(const char *s)
{
	while (*s)
		tx_put((uint8_t)*s++);
}

static void tx_u32(uint32_t v)
{
	char digits[11];
	uint8_t n = 0;
	do {
		digits[n++] = (char)('0' + v % 10);
		v /= 10;
	} while (v);
	while (n)
		tx_put((uint8_t)digits[--n]);
}

static void tx_hex8(uint8_t v)
{
	static const char hex[] = "0123456789abcdef";
	tx_str("0x");
	tx_put((uint8_t)hex[v >> 4]);
	tx_put((uint8_t)hex[v & 15]);
}

static void banner(void)
{
	tx_str("PROBE v1 mcusr=");
	tx_hex8(boot_mcusr);
	tx_put('\n');
}

static void command(uint8_t c)
{
	uint8_t *const ee0 = (uint8_t *)0;
	switch (c) {
	case 'h':
		banner();
		break;
	case 'a': {
		uint16_t counts;
		uint32_t n;
		ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
			counts = adc_last;
			n = adc_count;
		}
		tx_str("A ");
		tx_u32(counts);
		tx_put(' ');
		tx_u32(n);
		tx_put('\n');
		break;
	}
	case 'i': {
		uint8_t v = (uint8_t)(eeprom_read_byte(ee0) + 1);
		eeprom_update_byte(ee0, v);
		tx_str("I ");
		tx_u32(v);
		tx_put('\n');
		break;
	}
	case 'r':
		tx_str("R ");
		tx_u32(eeprom_read_byte(ee0));
		tx_put('\n');
		break;
	case 'o':
		tx_str("O ");
		tx_u32(rx_overflows);
		tx_put(' ');
		tx_u32(tx_overflows);
		tx_put('\n');
		break;
	case 'c':
		cli();
		_delay_ms(1);
		sei();
		tx_str("C\n");
		break;
	case 'x':
		tx_str("X\n");
		while (tx_tail != tx_head || !(UCSR0A & (1 << UDRE0)))
			;
		cli();
		sleep_enable();
		sleep_cpu(); /* interrupts off: simavr ends the run */
		break;
	default:
		break; /* other letters: ignored */
	}
}

int main(void)
{
	boot_mcusr = MCUSR;
	MCUSR = 0;

	UCSR0A = (1 << U2X0);
	UBRR0 = 1; /* 16 MHz / (8 * (1 + 1)) = 1 Mbaud */
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);

	ADMUX = (1 << REFS0); /* AVCC reference, ADC0 */
	ADCSRA = (1 << ADEN) | (1 << ADIE) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);

	TCCR1A = 0;
	OCR1A = (uint16_t)(F_CPU / 8 / 1000 - 1); /* 1 kHz */
	TCCR1B = (1 << WGM12) | (1 << CS11);      /* CTC, prescaler 8 */
	TIMSK1 = (1 << OCIE1A);

	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
	banner();

	for (;;) {
		cli();
		if (rx_tail == rx_head) {
			sleep_enable();
			sei();
			sleep_cpu(); /* the instruction after sei always runs: no lost wake-up */
			sleep_disable();
		}
		sei();
		while (rx_tail != rx_head) {
			uint8_t b = rx_buf[rx_tail];
			if (b >= 'a' && b <= 'z') {
				rx_tail = (uint8_t)((rx_tail + 1) & (PROBE_RING - 1));
				command(b);
			} else {
				if (!tx_room())
					break; /* echo only when it fits: backpressure, not loss */
				rx_tail = (uint8_t)((rx_tail + 1) & (PROBE_RING - 1));
				tx_put(b);
			}
		}
	}
}
