// Bounded single-producer / single-consumer ring shared between one ISR and loop().
// uint8_t indices are read and written in one instruction on AVR, so neither side needs to
// disable interrupts: the producer owns `head`, the consumer owns `tail`. One slot stays empty to
// tell full from empty, so the capacity is N - 1. A push into a full ring is refused and counted;
// the counter is a free-running uint8_t written only by the producer, and the consumer
// accumulates its differences into a wide counter (see sg_ring_take_overflows).
#pragma once
#include <stdint.h>

#include "sg_config.h"

template <typename T, uint16_t N>
struct sg_ring {
    static_assert(N >= 2 && N <= 256 && (N & (N - 1)) == 0, "ring size must be a power of two <= 256");
    static constexpr uint8_t kMask = (uint8_t)(N - 1);

    T items[N];
    volatile uint8_t head;       // next slot to write; producer only
    volatile uint8_t tail;       // next slot to read; consumer only
    volatile uint8_t overflows;  // producer only; wraps, read as a difference
    uint8_t overflows_seen;      // consumer only

    SG_ALWAYS_INLINE void init() {
        head = 0;
        tail = 0;
        overflows = 0;
        overflows_seen = 0;
    }
    static constexpr uint16_t capacity() { return N - 1; }

    // Producer side.
    SG_ALWAYS_INLINE bool push(const T& item) {
        const uint8_t h = head;
        const uint8_t next = (uint8_t)((h + 1u) & kMask);
        if (next == tail) {
            overflows = (uint8_t)(overflows + 1u);
            return false;
        }
        items[h] = item;
        SG_BARRIER();  // the item must be in place before the consumer can see it
        head = next;
        return true;
    }
    // In place: the producer may write the free slots items[head], items[head + 1], ...
    // (modulo N) directly, then hand them over with one head update.
    SG_ALWAYS_INLINE void publish(uint8_t new_head) {
        SG_BARRIER();  // the items must be in place before the consumer can see them
        head = (uint8_t)(new_head & kMask);
    }
    SG_ALWAYS_INLINE uint8_t free_slots() const {
        const uint8_t h = head;
        const uint8_t t = tail;
        return (uint8_t)(capacity() - ((uint8_t)(h - t) & kMask));
    }

    // Consumer side.
    SG_ALWAYS_INLINE bool pop(T* item) {
        const uint8_t t = tail;
        if (t == head) return false;
        SG_BARRIER();
        *item = items[t];
        SG_BARRIER();  // read the slot before handing it back to the producer
        tail = (uint8_t)((t + 1u) & kMask);
        return true;
    }
    SG_ALWAYS_INLINE uint8_t count() const {
        const uint8_t h = head;
        const uint8_t t = tail;
        return (uint8_t)((uint8_t)(h - t) & kMask);
    }
    // Overflows since the last call (at most 255 between calls, far more than a loop pass sees).
    SG_ALWAYS_INLINE uint8_t take_overflows() {
        const uint8_t now = overflows;
        const uint8_t delta = (uint8_t)(now - overflows_seen);
        overflows_seen = now;
        return delta;
    }
};
