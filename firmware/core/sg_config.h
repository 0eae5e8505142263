// Build-time configuration shared by the AVR build and the host harness.
// Options come from the command line (make BAUD=... UNLOCK_RATE=1, or platformio.ini build_flags);
// impossible combinations stop the build here rather than misbehave on the bench.
#pragma once
#include "protocol_generated.h"

#ifndef SG_BAUD
#define SG_BAUD SG_DEFAULT_BAUD
#endif

#if SG_MAX_RATE_FOR_BAUD(SG_BAUD) == 0
#error "SG_BAUD has no [[baud_rates]] entry in protocol/messages.toml (choose 1000000, 500000, 250000 or 115200)"
#endif

// The cycle arithmetic (t_us carries cycles / 16, UART divisors, ACK millihertz) assumes 16 MHz.
#ifndef F_CPU
#define F_CPU 16000000UL
#endif
#if F_CPU != 16000000UL
#error "stiffgrip firmware is specified for F_CPU = 16000000UL (see PROTOCOL.md section 3)"
#endif
#define SG_CYCLES_PER_US (F_CPU / 1000000UL)

// SET_RATE ceiling: the spec's figure for the baud, or 10 kHz for benchmark builds that measure
// where the link breaks. A release build must never accept rates the link cannot carry.
#ifdef SG_UNLOCK_RATE
#define SG_MAX_RATE_HZ 10000u
#else
#define SG_MAX_RATE_HZ SG_MAX_RATE_FOR_BAUD(SG_BAUD)
#endif

// The boot rate when the settings record is invalid: the spec's default, capped by what the
// link carries (a 115200-baud build cannot stream 1 kHz, so it boots at its 500 Hz ceiling).
#if SG_DEFAULT_RATE_HZ > SG_MAX_RATE_HZ
#define SG_BOOT_RATE_HZ SG_MAX_RATE_HZ
#else
#define SG_BOOT_RATE_HZ SG_DEFAULT_RATE_HZ
#endif
#if SG_BOOT_RATE_HZ < SG_MIN_RATE_HZ
#error "the spec's min_rate_hz is above the ceiling for this baud"
#endif

// For the few small functions an ISR calls (ring push/pop): a real call from an ISR makes
// avr-gcc save every call-clobbered register (12 push/pop pairs, ~50 cycles) around it.
#define SG_ALWAYS_INLINE inline __attribute__((always_inline))

// Compiler barrier between the data and index accesses of an ISR-shared ring: volatile orders
// volatile accesses only, and the element stores are not volatile.
#ifdef __AVR__
#define SG_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#include <atomic>
#define SG_BARRIER() std::atomic_signal_fence(std::memory_order_seq_cst)
#endif
