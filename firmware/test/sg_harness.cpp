// Host harness: the portable firmware core (firmware/core) driven over stdin/stdout, built with
// ASan/UBSan by `make -C firmware host` and run by tests/test_firmware_*.py.
//
// Protocol: one command per input line; numbers are decimal, byte strings are hex ("-" = none).
// Every command prints zero or more result lines and then a line "end", so a client can batch
// many commands and read the answers in order. Lines starting with '#' and blank lines are
// ignored (no "end"). A bad command prints "error <text>" then "end".
//
// Codec (stateless):
//   crc <hex>                              -> crc <value>
//   encode <msg_id> <seq> <payload_hex>    -> wire <hex>              (COBS + 0x00)
//   decode <hex>                           -> per finished frame, in order:
//                                             ok <msg_id> <seq> <payload_hex>  |  reject <reason>
//                                             (a fresh stream decoder; a trailing unfinished frame
//                                             is ignored)
//   force <model> <tare> <c0> <c1> <c2> <c3> <counts>
//                                          -> force <mn>   (c* as 8-hex-digit IEEE-754 bit patterns)
//   period <rate_hz>                       -> period <cycles> <prescaler> <ocr> <millihertz>
//
// Device (the sg_device logic on a fake board; time is simulated in CPU cycles at 16 MHz):
//   reset [reset_cause]     power-cycle: keep the EEPROM, clear everything else, time = 0, boot
//                           (HELLO queued, sampler started). The harness starts reset with cause 1.
//   adc <counts>            ADC value for the following conversions
//   advance <us>            run: Timer1 compares produce (t_us, counts) at the configured period,
//                           the UART drains the TX ring (255 bytes) at baud/10 bytes/s, EEPROM writes
//                           take 3.4 ms; loop() (sg_device_poll) runs after every event
//   stall <us>              the same, but loop() does not run (to overflow the rings)
//   rx <hex>                deliver bytes one at a time, loop() running after each
//   rxburst <hex>           push all bytes into the 64-slot RX ring without running loop()
//   tx                      -> tx <hex>   bytes the UART has put on the wire since the last tx
//   counters                -> counters <name>=<value> ... (the STATUS counters + state)
//   eeprom                  -> eeprom <hex of all 1024 bytes>
//   eeprom_load <hex>       overwrite the EEPROM from address 0 (takes effect at the next reset)
//   eeprom_stuck <addr> <v> a failing cell: writes to addr are ignored, reads return v
//   eeprom_stuck off        heal it
//   now                     -> now <us>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "sg_calib.h"
#include "sg_crc.h"
#include "sg_device.h"
#include "sg_frame.h"
#include "sg_frame_encode.h"
#include "sg_sampler.h"

namespace {

const uint64_t kCyclesPerMs = F_CPU / 1000u;
const uint64_t kCyclesPerTxByte = (uint64_t)F_CPU * 10u / SG_BAUD;  // start + 8 data + stop
const uint64_t kEepromWriteCycles = (uint64_t)F_CPU / 1000000u * 3400u;
const size_t kEepromSize = 1024;

std::string to_hex(const uint8_t* data, size_t n) {
    if (n == 0) return "-";
    static const char digits[] = "0123456789abcdef";
    std::string s;
    s.reserve(n * 2);
    for (size_t i = 0; i < n; ++i) {
        s.push_back(digits[data[i] >> 4]);
        s.push_back(digits[data[i] & 15]);
    }
    return s;
}

bool from_hex(const std::string& text, std::vector<uint8_t>* out) {
    out->clear();
    if (text == "-") return true;
    if (text.size() % 2) return false;
    for (size_t i = 0; i < text.size(); i += 2) {
        char pair[3] = {text[i], text[i + 1], 0};
        char* end = nullptr;
        const long v = strtol(pair, &end, 16);
        if (*end != 0) return false;
        out->push_back((uint8_t)v);
    }
    return true;
}

// ------------------------------------------------------------------ fake board
struct fake_board {
    uint64_t now = 0;  // cycles since reset
    uint16_t adc = 512;
    uint8_t eeprom[kEepromSize];
    uint64_t eeprom_busy_until = 0;
    int stuck_address = -1;
    uint8_t stuck_value = 0;

    sg_tx_ring_t tx;  // the same ring and capacity as the AVR glue
    uint64_t tx_next_done = 0;  // when the byte being shifted out leaves the wire
    bool tx_shifting = false;
    std::vector<uint8_t> wire;

    sg_sampler_config_t config{};
    sg_sampler_config_t pending{};
    bool pending_valid = false;
    bool running = false;
    uint64_t next_compare = 0;
    sg_clock_t clock{};

    sg_device_hw_t hw{};
    sg_device_t device;

    fake_board() { memset(eeprom, 0xFF, sizeof eeprom); }

    static fake_board* self(void* c) { return static_cast<fake_board*>(c); }
    static uint16_t hw_tx_free(void* c) { return self(c)->tx.free_slots(); }
    static void hw_tx_put(void* c, uint8_t b) {
        fake_board* f = self(c);
        if (!f->tx.push(b)) {
            fprintf(stderr, "harness: device wrote past tx_free\n");
            abort();
        }
        f->start_shift();
    }
    static uint32_t hw_millis(void* c) { return (uint32_t)(self(c)->now / kCyclesPerMs); }
    static bool hw_eeprom_ready(void* c) { return self(c)->now >= self(c)->eeprom_busy_until; }
    static uint8_t hw_eeprom_read(void* c, uint16_t a) {
        fake_board* f = self(c);
        if (a >= kEepromSize) abort();
        if ((int)a == f->stuck_address) return f->stuck_value;
        return f->eeprom[a];
    }
    static void hw_eeprom_write(void* c, uint16_t a, uint8_t v) {
        fake_board* f = self(c);
        if (a >= kEepromSize || f->now < f->eeprom_busy_until) {
            fprintf(stderr, "harness: EEPROM write while busy or out of range\n");
            abort();
        }
        f->eeprom_busy_until = f->now + kEepromWriteCycles;
        if ((int)a != f->stuck_address) f->eeprom[a] = v;
    }
    static void hw_set_rate(void* c, const sg_sampler_config_t* config) {
        fake_board* f = self(c);
        if (!f->running) {
            // Boot: the timer starts counting now; the first compare ends the first period.
            f->config = *config;
            f->running = true;
            f->next_compare = f->now + config->period_cycles;
        } else {
            f->pending = *config;
            f->pending_valid = true;
        }
    }

    void start_shift() {
        if (!tx_shifting && tx.count() > 0) {
            tx_shifting = true;
            tx_next_done = now + kCyclesPerTxByte;
        }
    }

    void boot(uint8_t reset_cause) {
        now = 0;
        eeprom_busy_until = 0;
        tx.init();
        tx_shifting = false;
        wire.clear();
        running = false;
        pending_valid = false;
        sg_clock_init(&clock);
        hw = {this, hw_tx_free, hw_tx_put, hw_millis, hw_eeprom_ready, hw_eeprom_read, hw_eeprom_write,
              hw_set_rate};
        sg_device_init(&device, &hw, SG_BOARD_UNO, reset_cause);
        sg_device_start(&device);
        loop();
    }

    void loop() {
        // loop() spins; a few passes settle everything that needs no new event.
        for (int i = 0; i < 16 && sg_device_poll(&device); ++i) {
        }
    }

    void run(uint64_t cycles, bool poll) {
        const uint64_t end = now + cycles;
        for (;;) {
            uint64_t next = end;
            if (running && next_compare < next) next = next_compare;
            if (tx_shifting && tx_next_done < next) next = tx_next_done;
            const uint64_t next_ms = (now / kCyclesPerMs + 1) * kCyclesPerMs;
            if (next_ms < next) next = next_ms;
            if (eeprom_busy_until > now && eeprom_busy_until < next) next = eeprom_busy_until;
            now = next;
            if (tx_shifting && now >= tx_next_done) {
                uint8_t b;
                tx.pop(&b);
                wire.push_back(b);
                tx_shifting = false;
                start_shift();
            }
            if (running && now >= next_compare) {
                // Timer1 compare + ADC conversion, as the two ISRs do it.
                const uint32_t t_us = sg_clock_advance(&clock, config.period_cycles);
                device.samples.push(sg_sample_t{t_us, adc});
                if (pending_valid) {
                    config = pending;
                    pending_valid = false;
                }
                next_compare += config.period_cycles;
            }
            if (poll) loop();
            if (now >= end) break;
        }
    }
};

fake_board* board = nullptr;

void reply(const std::string& line) { std::cout << line << '\n'; }

bool parse_u(const std::string& s, unsigned long long* v) {
    if (s.empty()) return false;
    char* end = nullptr;
    *v = strtoull(s.c_str(), &end, 0);
    return *end == 0;
}

float f32_from_bits(const std::string& s, bool* ok) {
    unsigned long long bits = 0;
    *ok = parse_u("0x" + s, &bits) && s.size() == 8;
    const uint32_t b = (uint32_t)bits;
    float f;
    memcpy(&f, &b, 4);
    return f;
}

void command(const std::vector<std::string>& a) {
    const std::string& op = a[0];
    std::vector<uint8_t> bytes;
    unsigned long long n0 = 0, n1 = 0;
    if (op == "crc" && a.size() == 2 && from_hex(a[1], &bytes)) {
        reply("crc " + std::to_string(sg_crc16(bytes.data(), bytes.size())));
    } else if (op == "encode" && a.size() == 4 && parse_u(a[1], &n0) && parse_u(a[2], &n1) &&
               from_hex(a[3], &bytes) && bytes.size() <= SG_MAX_PAYLOAD) {
        const std::vector<uint8_t> wire =
            sg_frame_encode((uint8_t)n0, (uint8_t)n1, bytes.data(), (uint8_t)bytes.size());
        reply("wire " + to_hex(wire.data(), wire.size()));
    } else if (op == "decode" && a.size() == 2 && from_hex(a[1], &bytes)) {
        static sg_frame_decoder_t decoder;
        sg_frame_decoder_init(&decoder);
        for (uint8_t b : bytes) {
            uint16_t length = 0;
            const sg_frame_result_t r = sg_frame_decoder_feed(&decoder, b, &length);
            if (r == SG_FRAME_NONE) continue;
            if (r == SG_FRAME_OK) {
                reply("ok " + std::to_string(decoder.buffer[0]) + " " + std::to_string(decoder.buffer[1]) +
                      " " + to_hex(decoder.buffer + 2, length - 4u));
            } else {
                reply(std::string("reject ") + sg_frame_result_name(r));
            }
        }
    } else if (op == "force" && a.size() == 8) {
        unsigned long long model = 0, tare = 0, counts = 0;
        bool ok = parse_u(a[1], &model) && parse_u(a[2], &tare) && parse_u(a[7], &counts);
        sg_calibration_record_t r{};
        bool k0, k1, k2, k3;
        r.model = (uint8_t)model;
        r.tare_counts = (uint16_t)tare;
        r.c0 = f32_from_bits(a[3], &k0);
        r.c1 = f32_from_bits(a[4], &k1);
        r.c2 = f32_from_bits(a[5], &k2);
        r.c3 = f32_from_bits(a[6], &k3);
        if (!(ok && k0 && k1 && k2 && k3)) return reply("error bad force arguments");
        reply("force " + std::to_string(sg_calib_force_mn(&r, sg_calib_usable(&r), (uint16_t)counts)));
    } else if (op == "period" && a.size() == 2 && parse_u(a[1], &n0) && n0 >= 1 && n0 <= 65535) {
        sg_sampler_config_t c;
        sg_sampler_configure((uint16_t)n0, &c);
        reply("period " + std::to_string(c.period_cycles) + " " + std::to_string(c.prescaler) + " " +
              std::to_string(c.ocr) + " " + std::to_string(sg_sampler_millihertz(c.period_cycles)));
    } else if (op == "reset" && a.size() <= 2) {
        unsigned long long cause = 1;
        if (a.size() == 2 && !parse_u(a[1], &cause)) return reply("error bad reset cause");
        board->boot((uint8_t)cause);
    } else if (op == "adc" && a.size() == 2 && parse_u(a[1], &n0) && n0 <= 1023) {
        board->adc = (uint16_t)n0;
    } else if ((op == "advance" || op == "stall") && a.size() == 2 && parse_u(a[1], &n0)) {
        board->run(n0 * SG_CYCLES_PER_US, op == "advance");
    } else if (op == "rx" && a.size() == 2 && from_hex(a[1], &bytes)) {
        for (uint8_t b : bytes) {
            board->device.rx.push(b);
            board->loop();
        }
    } else if (op == "rxburst" && a.size() == 2 && from_hex(a[1], &bytes)) {
        for (uint8_t b : bytes) board->device.rx.push(b);
    } else if (op == "tx" && a.size() == 1) {
        reply("tx " + to_hex(board->wire.data(), board->wire.size()));
        board->wire.clear();
    } else if (op == "counters" && a.size() == 1) {
        const sg_device_t& d = board->device;
        const sg_counters_t& c = d.counters;
        std::ostringstream s;
        s << "counters samples_taken=" << c.samples_taken << " samples_dropped_tx=" << c.samples_dropped_tx
          << " sample_overruns=" << c.sample_overruns << " rx_frames_ok=" << c.rx_frames_ok
          << " rx_frames_rejected=" << c.rx_frames_rejected << " rx_overflows=" << c.rx_overflows
          << " adc_saturations=" << c.adc_saturations << " control_overflows=" << c.control_overflows
          << " rate_hz=" << d.rate_hz << " streaming=" << (int)d.streaming
          << " calibration_valid=" << (int)d.calibration_valid << " calibration_crc=" << d.calibration_crc
          << " busy=" << (int)sg_device_busy(&d);
        reply(s.str());
    } else if (op == "eeprom" && a.size() == 1) {
        reply("eeprom " + to_hex(board->eeprom, kEepromSize));
    } else if (op == "eeprom_load" && a.size() == 2 && from_hex(a[1], &bytes) && bytes.size() <= kEepromSize) {
        memcpy(board->eeprom, bytes.data(), bytes.size());
    } else if (op == "eeprom_stuck" && a.size() == 2 && a[1] == "off") {
        board->stuck_address = -1;
    } else if (op == "eeprom_stuck" && a.size() == 3 && parse_u(a[1], &n0) && parse_u(a[2], &n1) &&
               n0 < kEepromSize && n1 <= 255) {
        board->stuck_address = (int)n0;
        board->stuck_value = (uint8_t)n1;
    } else if (op == "now" && a.size() == 1) {
        reply("now " + std::to_string(board->now / SG_CYCLES_PER_US));
    } else {
        reply("error bad command: " + op);
    }
}

}  // namespace

int main() {
    std::ios::sync_with_stdio(false);
    board = new fake_board();
    board->boot(1);
    std::string line;
    while (std::getline(std::cin, line)) {
        std::istringstream in(line);
        std::vector<std::string> args;
        std::string word;
        while (in >> word) args.push_back(word);
        if (args.empty() || args[0][0] == '#') continue;
        command(args);
        std::cout << "end\n";
        std::cout.flush();
    }
    delete board;
    return 0;
}
