#include "sg_cobs.h"

uint16_t sg_cobs_encode_source(sg_cobs_source_fn source, const void* context, uint16_t length,
                               const sg_sink_t* sink) {
    uint16_t written = 0;
    uint16_t i = 0;
    for (;;) {
        // Look ahead for the next zero (at most 254 bytes) so the code byte can precede its
        // block without buffering it.
        uint8_t run = 0;
        while (run < 254u && (uint16_t)(i + run) < length && source(context, (uint16_t)(i + run)) != 0) {
            ++run;
        }
        sink->put(sink->context, (uint8_t)(run + 1u));
        ++written;
        for (uint8_t k = 0; k < run; ++k) sink->put(sink->context, source(context, (uint16_t)(i + k)));
        written = (uint16_t)(written + run);
        i = (uint16_t)(i + run);
        if (run == 254u) {
            if (i >= length) break;  // a full block at the end needs no closing code byte
            continue;                // a full block implies no zero: keep going from here
        }
        if (i >= length) break;
        ++i;  // skip the zero that this block's code byte stands for
    }
    return written;
}

namespace {
uint8_t source_buffer(const void* context, uint16_t index) {
    return static_cast<const uint8_t*>(context)[index];
}
struct buffer_writer {
    uint8_t* out;
    uint16_t n;
};
void put_buffer(void* context, uint8_t byte) {
    buffer_writer* w = static_cast<buffer_writer*>(context);
    w->out[w->n++] = byte;
}
}  // namespace

uint16_t sg_cobs_encode(const uint8_t* in, uint16_t length, uint8_t* out) {
    buffer_writer writer = {out, 0};
    const sg_sink_t sink = {put_buffer, &writer};
    return sg_cobs_encode_source(source_buffer, in, length, &sink);
}

bool sg_cobs_decode(const uint8_t* in, uint16_t length, uint8_t* out, uint16_t* out_length) {
    uint16_t i = 0;
    uint16_t n = 0;
    while (i < length) {
        const uint8_t code = in[i];
        if (code == 0 || (uint16_t)(i + code) > length) return false;
        ++i;
        for (uint8_t k = 1; k < code; ++k) {
            if (in[i] == 0) return false;
            out[n++] = in[i++];
        }
        if (code != 0xFFu && i < length) out[n++] = 0;
    }
    *out_length = n;
    return true;
}
