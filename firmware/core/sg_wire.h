// Payload fields on the wire: little-endian put/get per field type, and SG_PAYLOAD, which turns
// one of protocol_generated.h's field lists into a plain struct with explicit encode/decode
// functions (no packed-struct casts, so it is the same on AVR and on the host).
//
// A field list is an X-macro: SG_HELLO_FIELDS(X) expands to X(u8, protocol_version) X(u32,
// schema_hash) ..., one X(type, name) per field in spec order. A tail list names the one
// variable-length `bytes` field a message may end with (SG_NO_TAIL when it has none).
// protocol_generated.h includes this header after its constants and instantiates SG_PAYLOAD once
// per message and EEPROM record.
#pragma once
#include <stdint.h>
#include <string.h>

typedef uint8_t sg_u8_t;
typedef uint16_t sg_u16_t;
typedef uint32_t sg_u32_t;
typedef int32_t sg_i32_t;
typedef float sg_f32_t;

static inline uint8_t sg_put_u8(uint8_t* p, uint8_t v) { p[0] = v; return 1; }
static inline uint8_t sg_put_u16(uint8_t* p, uint16_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); return 2;
}
static inline uint8_t sg_put_u32(uint8_t* p, uint32_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
    return 4;
}
static inline uint8_t sg_put_i32(uint8_t* p, int32_t v) { return sg_put_u32(p, (uint32_t)v); }
static inline uint8_t sg_put_f32(uint8_t* p, float v) {
    uint32_t bits; memcpy(&bits, &v, 4); return sg_put_u32(p, bits);
}
static inline uint8_t sg_get_u8(const uint8_t* p) { return p[0]; }
static inline uint16_t sg_get_u16(const uint8_t* p) {
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static inline uint32_t sg_get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline int32_t sg_get_i32(const uint8_t* p) { return (int32_t)sg_get_u32(p); }
static inline float sg_get_f32(const uint8_t* p) {
    uint32_t bits = sg_get_u32(p); float v; memcpy(&v, &bits, 4); return v;
}

// A function, not an expression in the macro: `length < 0u` for an empty payload would trip
// -Wtype-limits (-Werror) at every message without fields. A fixed size is one compare.
static inline bool sg_payload_length_fits(uint8_t length, uint8_t min_length, uint8_t max_length) {
    if (min_length == max_length) return length == min_length;
    return length >= min_length && length <= max_length;
}

#define SG_NO_TAIL(X)

#define SG_FIELD_MEMBER(type, name) sg_##type##_t name;
#define SG_FIELD_PUT(type, name) n += sg_put_##type(out + n, m->name);
#define SG_FIELD_GET(type, name) m->name = sg_get_##type(in + n); n += (uint8_t)sizeof(sg_##type##_t);
#define SG_TAIL_MEMBER(name) uint8_t name##_length; uint8_t name[SG_MAX_PAYLOAD];
#define SG_TAIL_PUT(name) for (uint8_t i = 0; i < m->name##_length; ++i) out[n++] = m->name[i];
#define SG_TAIL_GET(name) \
    m->name##_length = (uint8_t)(length - n); \
    for (uint8_t i = 0; i < m->name##_length; ++i) m->name[i] = in[n + i];

// struct prefix_t, and
//   uint8_t prefix_encode(const prefix_t* m, uint8_t* out): writes the payload into out (room for
//       max_length bytes); returns its length;
//   bool prefix_decode(const uint8_t* in, uint8_t length, prefix_t* m): reads a payload; false
//       when its length is outside min_length..max_length.
#define SG_PAYLOAD(prefix, FIELDS, TAIL, min_length, max_length)                              \
    struct prefix##_t { FIELDS(SG_FIELD_MEMBER) TAIL(SG_TAIL_MEMBER) };                        \
    static inline uint8_t prefix##_encode(const prefix##_t* m, uint8_t* out) {                 \
        uint8_t n = 0;                                                                         \
        (void)m; (void)out;                                                                    \
        FIELDS(SG_FIELD_PUT) TAIL(SG_TAIL_PUT)                                                 \
        return n;                                                                              \
    }                                                                                          \
    static inline bool prefix##_decode(const uint8_t* in, uint8_t length, prefix##_t* m) {     \
        if (!sg_payload_length_fits(length, min_length, max_length)) return false;            \
        uint8_t n = 0;                                                                         \
        (void)in; (void)m; (void)n;                                                            \
        FIELDS(SG_FIELD_GET) TAIL(SG_TAIL_GET)                                                 \
        return true;                                                                           \
    }
