/*
 * sg_simavr: run an AVR ELF (the stiffgrip firmware) in simavr 1.6 behind a pty.
 *
 *   sg_simavr --elf firmware.elf [--mcu atmega328p] [--freq 16000000] [--vcc-mv 5000]
 *             [--voltage-mv MV | --waveform FILE] [--eeprom FILE] [--uart-log FILE]
 *             [--unpaced] [--run-for SECONDS] [--exit-on-eof] [--no-reset-on-open] [-v]
 *
 * stdout: line 1 is the pty slave path; after that, one JSON line per stdin command and a
 *         final stats line (with an "exit" key) when the runner stops.
 * stderr: human-readable errors and warnings, including simavr's own log.
 *
 * Design notes (simavr 1.6 behaviour this runner relies on; see firmware/sim/README.md):
 * - UART0 is bridged to a pty by this file rather than by parts/uart_pty, so that the
 *   host->device direction can be fed at the wire rate (one byte per UART frame time, only
 *   while RXEN is set and simavr's 63-byte input FIFO has room), with no loss and no
 *   thread.
 * - Simulated time is paced to CLOCK_MONOTONIC unless --unpaced. simavr's own sleep hook
 *   (usleep while the CPU sleeps) is replaced: it only counts sleeping cycles here.
 * - ADC0 gets its value in the ADC_IRQ_OUT_TRIGGER callback, i.e. when the firmware starts
 *   a conversion; simavr turns it into counts as floor(mV * 1023 / Vref_mV), clipped at 1023.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>
#include <sim_cycle_timers.h>
#include <sim_time.h>
#include <avr_uart.h>
#include <avr_adc.h>
#include <avr_eeprom.h>

#define SG_EXIT_OK 0
#define SG_EXIT_USAGE 2     /* bad option, bad ELF, unreadable file */
#define SG_EXIT_CRASH 3     /* the simulated firmware crashed */
#define SG_EXIT_SYSTEM 4    /* pty, file or memory failure while running */

#define SG_TX_RING 65536u   /* device->host bytes waiting for the pty (power of two) */
#define SG_RX_RING 65536u   /* host->device bytes waiting for the UART (power of two) */
#define SG_SLICE_US 100u    /* simulated time between I/O services, microseconds */
#define SG_MAX_LAG_NS 50000000LL  /* behind the wall clock by more: re-anchor the pacing */
#define SG_LINE_MAX 512
#define SG_OPEN_RESET_NS 20000000LL /* reset-on-open comes this long after the open */

/* A byte ring with free-running 32-bit indices. */
typedef struct {
	uint8_t *buf;
	uint32_t size; /* power of two */
	uint32_t head; /* write index */
	uint32_t tail; /* read index */
} sg_ring_t;

typedef struct {
	double t_s;
	uint32_t mv;
} sg_wave_point_t;

typedef struct {
	/* options */
	const char *elf_path;
	const char *mcu;
	uint32_t freq_hz;
	uint32_t vcc_mv;
	uint32_t voltage_mv;
	const char *waveform_path;
	const char *eeprom_path;
	const char *uart_log_path;
	bool unpaced;
	double run_for_s;
	bool exit_on_eof;
	bool reset_on_open;
	int verbose;

	/* simulation */
	avr_t *avr;
	avr_uart_t *uart;
	avr_irq_t *irq_uart_in;
	avr_irq_t *irq_adc0;
	uint8_t *eeprom;        /* simavr's own EEPROM array */
	uint8_t *eeprom_shadow; /* last saved/seen contents */
	uint32_t eeprom_size;

	/* ADC input */
	sg_wave_point_t *wave;
	size_t wave_len;
	bool wave_active;

	/* UART bridge */
	int pty_master;
	char pty_path[128];
	bool pty_reader;        /* some program has the slave open */
	bool pty_connected;     /* ... and the firmware's output goes to it */
	int64_t open_reset_at_ns; /* wall time of the pending reset-on-open, 0 when none */
	sg_ring_t tx;
	sg_ring_t rx;
	avr_cycle_count_t rx_next_cycle; /* earliest cycle for the next host->device byte */
	FILE *uart_log;

	/* stdin commands */
	bool stdin_open;
	char line[SG_LINE_MAX];
	size_t line_len;
	bool line_overflow;

	/* pacing */
	int64_t anchor_wall_ns;
	uint64_t anchor_sim_ns;
	int64_t start_wall_ns;

	/* statistics */
	uint64_t sleep_cycles;
	uint64_t isr_cycles;
	uint64_t uart_tx_bytes;
	uint64_t uart_rx_bytes;
	uint64_t uart_tx_dropped;
	uint32_t uart_rx_fifo_max;
	uint64_t adc_conversions;
	uint64_t resets;
	uint64_t pty_opens;
	uint64_t eeprom_saves;
	uint64_t pace_slips;
	double pace_max_lag_s;
} sg_t;

static sg_t g;
static volatile sig_atomic_t g_signal;

/* ------------------------------------------------------------------------------------------ */
/* small helpers */

static void sg_die(int code, const char *fmt, ...) __attribute__((noreturn, format(printf, 2, 3)));

static void sg_die(int code, const char *fmt, ...)
{
	va_list ap;
	fputs("sg_simavr: error: ", stderr);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
	exit(code);
}

static void sg_warn(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

static void sg_warn(const char *fmt, ...)
{
	va_list ap;
	fputs("sg_simavr: warning: ", stderr);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
}

static int64_t sg_wall_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static uint64_t sg_sim_ns(void)
{
	/* exact for any frequency: split to avoid overflow of cycle * 1e9 */
	uint64_t c = g.avr->cycle, f = g.avr->frequency;
	return (c / f) * 1000000000ULL + (c % f) * 1000000000ULL / f;
}

static double sg_sim_s(void)
{
	return (double)g.avr->cycle / (double)g.avr->frequency;
}

static void sg_ring_init(sg_ring_t *r, uint32_t size)
{
	r->buf = malloc(size);
	if (!r->buf)
		sg_die(SG_EXIT_SYSTEM, "out of memory");
	r->size = size;
	r->head = r->tail = 0;
}

static uint32_t sg_ring_used(const sg_ring_t *r) { return r->head - r->tail; }
static uint32_t sg_ring_free(const sg_ring_t *r) { return r->size - sg_ring_used(r); }
static void sg_ring_clear(sg_ring_t *r) { r->tail = r->head; }

static bool sg_ring_put(sg_ring_t *r, uint8_t b)
{
	if (sg_ring_free(r) == 0)
		return false;
	r->buf[r->head++ & (r->size - 1)] = b;
	return true;
}

static int sg_ring_get(sg_ring_t *r)
{
	if (sg_ring_used(r) == 0)
		return -1;
	return r->buf[r->tail++ & (r->size - 1)];
}

/* Contiguous readable span starting at tail. */
static uint32_t sg_ring_span(const sg_ring_t *r, uint8_t **p)
{
	uint32_t used = sg_ring_used(r);
	uint32_t off = r->tail & (r->size - 1);
	uint32_t to_end = r->size - off;
	*p = r->buf + off;
	return used < to_end ? used : to_end;
}

static bool sg_parse_u32(const char *s, uint32_t *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || *end != '\0' || !isfinite(v) || v < 0 || v > 4294967295.0)
		return false;
	*out = (uint32_t)llround(v);
	return true;
}

static bool sg_parse_double(const char *s, double *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || *end != '\0' || !isfinite(v))
		return false;
	*out = v;
	return true;
}

/* simavr's logger writes trace levels to stdout, which must stay clean JSON: send all to
 * stderr, filtered by -v. */
static void sg_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level <= LOG_ERROR + g.verbose) {
		fputs("simavr: ", stderr);
		vfprintf(stderr, fmt, ap);
	}
}

/* ------------------------------------------------------------------------------------------ */
/* ELF checks, so that a wrong file gives a message and not a libelf crash */

static void sg_check_elf(const char *path)
{
	struct stat st;
	if (stat(path, &st) != 0)
		sg_die(SG_EXIT_USAGE, "cannot read ELF '%s': %s (build it first, e.g. `make -C firmware`)",
				path, strerror(errno));
	if (!S_ISREG(st.st_mode))
		sg_die(SG_EXIT_USAGE, "ELF '%s' is not a regular file", path);
	FILE *f = fopen(path, "rb");
	if (!f)
		sg_die(SG_EXIT_USAGE, "cannot open ELF '%s': %s", path, strerror(errno));
	uint8_t h[52];
	size_t n = fread(h, 1, sizeof h, f);
	fclose(f);
	if (n < sizeof h || memcmp(h, "\177ELF", 4) != 0)
		sg_die(SG_EXIT_USAGE, "'%s' is not an ELF file (expected the .elf that avr-gcc links, "
				"not a .hex or .bin)", path);
	uint16_t machine = (uint16_t)(h[18] | (h[19] << 8));
	if (h[4] != 1 || h[5] != 1 || machine != 83 /* EM_AVR */)
		sg_die(SG_EXIT_USAGE, "'%s' is an ELF file but not for the AVR (e_machine %u, class %u); "
				"build it with avr-gcc", path, machine, h[4]);
}

/* ------------------------------------------------------------------------------------------ */
/* waveform file: "t_seconds millivolts" lines, piecewise constant, # comments */

static void sg_load_waveform(const char *path)
{
	FILE *f = fopen(path, "r");
	if (!f)
		sg_die(SG_EXIT_USAGE, "cannot open waveform '%s': %s", path, strerror(errno));
	char buf[256];
	size_t cap = 0;
	unsigned lineno = 0;
	while (fgets(buf, sizeof buf, f)) {
		lineno++;
		char *hash = strchr(buf, '#');
		if (hash)
			*hash = '\0';
		double t, mv;
		char extra;
		int k = sscanf(buf, "%lf %lf %c", &t, &mv, &extra);
		if (k <= 0)
			continue; /* blank or comment */
		if (k != 2 || !isfinite(t) || !isfinite(mv) || t < 0)
			sg_die(SG_EXIT_USAGE, "%s:%u: expected 't_seconds millivolts', got '%s'",
					path, lineno, strtok(buf, "\r\n"));
		if (g.wave_len && t < g.wave[g.wave_len - 1].t_s)
			sg_die(SG_EXIT_USAGE, "%s:%u: times must not decrease (%g after %g)",
					path, lineno, t, g.wave[g.wave_len - 1].t_s);
		if (g.wave_len == cap) {
			cap = cap ? cap * 2 : 64;
			g.wave = realloc(g.wave, cap * sizeof *g.wave);
			if (!g.wave)
				sg_die(SG_EXIT_SYSTEM, "out of memory");
		}
		g.wave[g.wave_len].t_s = t;
		g.wave[g.wave_len].mv = mv < 0 ? 0 : mv > 65535 ? 65535 : (uint32_t)llround(mv);
		g.wave_len++;
	}
	fclose(f);
	if (!g.wave_len)
		sg_die(SG_EXIT_USAGE, "waveform '%s' has no points", path);
	g.wave_active = true;
}

/* The input voltage now, in millivolts. */
static uint32_t sg_input_mv(void)
{
	if (!g.wave_active)
		return g.voltage_mv;
	double t = sg_sim_s();
	size_t lo = 0, hi = g.wave_len; /* last point with t_s <= t; the first before it */
	while (hi - lo > 1) {
		size_t mid = (lo + hi) / 2;
		if (g.wave[mid].t_s <= t)
			lo = mid;
		else
			hi = mid;
	}
	return g.wave[lo].mv;
}

/* ------------------------------------------------------------------------------------------ */
/* simavr hooks */

/* Replaces avr_callback_sleep_raw: no usleep (pacing is done in sg_service), just count.
 * simavr adds 1 + how_long cycles right after calling this. */
static void sg_sleep_hook(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr;
	g.sleep_cycles += 1 + how_long;
}

static void sg_adc_trigger_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	union { avr_adc_mux_t mux; uint32_t v; } e = { .v = value };
	g.adc_conversions++;
	if (e.mux.kind == ADC_MUX_SINGLE && e.mux.src == 0)
		avr_raise_irq(g.irq_adc0, sg_input_mv());
}

static void sg_uart_out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	uint8_t b = (uint8_t)value;
	g.uart_tx_bytes++;
	if (g.uart_log)
		fputc(b, g.uart_log);
	if (!g.pty_connected || !sg_ring_put(&g.tx, b))
		g.uart_tx_dropped++;
}

static uint32_t sg_uart_fifo_depth(void)
{
	return (uint32_t)(g.uart->input.write - g.uart->input.read) & (uart_fifo_fifo_size - 1);
}

/* simavr 1.6 (avr_uart_baud_write) always counts a parity bit, so an 8N1 byte takes 11 bit
 * times instead of 10 and the simulated link is 10% slow. Recompute the frame time from the
 * registers as the datasheet does; called every service tick, so a new baud rate takes effect
 * within SG_SLICE_US. */
static void sg_uart_fix_frame_time(void)
{
	avr_t *avr = g.avr;
	avr_uart_t *p = g.uart;
	static const uint8_t data_bits[8] = { 5, 6, 7, 8, 8, 8, 8, 9 };
	uint32_t ubrr = avr_regbit_get(avr, p->ubrrl) | ((uint32_t)avr_regbit_get(avr, p->ubrrh) << 8);
	uint32_t db = data_bits[avr_regbit_get(avr, p->ucsz) | (avr_regbit_get(avr, p->ucsz2) << 2)];
	uint32_t parity = p->r_ucsrc && (avr->data[p->r_ucsrc] & 0x30) ? 1 : 0; /* UPMn1:0 */
	uint32_t stop = 1 + avr_regbit_get(avr, p->usbs);
	avr_cycle_count_t cycles_per_bit = (ubrr + 1) * (avr_regbit_get(avr, p->u2x) ? 8 : 16);
	/* only replace simavr's own figure for these registers (not its 100 us reset default) */
	if (p->cycles_per_byte == cycles_per_bit * (1 + db + 1 + stop))
		p->cycles_per_byte = cycles_per_bit * (1 + db + parity + stop);
}

static avr_cycle_count_t sg_uart_cycles_per_byte(void)
{
	return g.uart->cycles_per_byte ? g.uart->cycles_per_byte : 1;
}

/* Feeds one host->device byte per UART frame time, and only while the receiver is on and
 * simavr's input FIFO has room, so nothing the host writes is lost. */
static avr_cycle_count_t sg_rx_feed_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	avr_cycle_count_t cpb = sg_uart_cycles_per_byte();
	if (sg_ring_used(&g.rx) == 0)
		return 0;
	bool rxen = avr_regbit_get(avr, g.uart->rxen);
	uint32_t depth = sg_uart_fifo_depth();
	if (!rxen || depth >= uart_fifo_fifo_size - 1)
		return when + cpb; /* wait: no loss */
	avr_raise_irq(g.irq_uart_in, (uint32_t)sg_ring_get(&g.rx));
	g.uart_rx_bytes++;
	depth = sg_uart_fifo_depth();
	if (depth > g.uart_rx_fifo_max)
		g.uart_rx_fifo_max = depth;
	g.rx_next_cycle = when + cpb;
	return sg_ring_used(&g.rx) ? when + cpb : 0;
}

static void sg_rx_kick(void)
{
	if (sg_ring_used(&g.rx) == 0 || avr_cycle_timer_status(g.avr, sg_rx_feed_timer, NULL))
		return;
	avr_cycle_count_t now = g.avr->cycle;
	avr_cycle_count_t delay = g.rx_next_cycle > now ? g.rx_next_cycle - now : 1;
	avr_cycle_timer_register(g.avr, delay, sg_rx_feed_timer, NULL);
}

/* Bounds how far one sleeping step can jump, so I/O is serviced every SG_SLICE_US. */
static avr_cycle_count_t sg_tick_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	return when + avr_usec_to_cycles(avr, SG_SLICE_US);
}

static void sg_arm_timers(void)
{
	/* avr_reset() (ours or the watchdog's) drops every cycle timer: re-arm ours */
	if (!avr_cycle_timer_status(g.avr, sg_tick_timer, NULL))
		avr_cycle_timer_register_usec(g.avr, SG_SLICE_US, sg_tick_timer, NULL);
	sg_rx_kick();
}

/* ------------------------------------------------------------------------------------------ */
/* EEPROM persistence */

static void sg_eeprom_save(void)
{
	if (!g.eeprom_path)
		return;
	char tmp[PATH_MAX];
	snprintf(tmp, sizeof tmp, "%s.tmp%ld", g.eeprom_path, (long)getpid());
	FILE *f = fopen(tmp, "wb");
	if (!f || fwrite(g.eeprom_shadow, 1, g.eeprom_size, f) != g.eeprom_size || fclose(f) != 0) {
		sg_warn("cannot write EEPROM file '%s': %s", tmp, strerror(errno));
		return;
	}
	if (rename(tmp, g.eeprom_path) != 0) {
		sg_warn("cannot replace EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
		unlink(tmp);
		return;
	}
	g.eeprom_saves++;
}

static void sg_eeprom_load(void)
{
	FILE *f = fopen(g.eeprom_path, "rb");
	if (!f) {
		if (errno == ENOENT)
			return; /* created on the first change, or at exit */
		sg_die(SG_EXIT_USAGE, "cannot open EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
	}
	uint8_t *buf = malloc(g.eeprom_size + 1);
	size_t n = fread(buf, 1, g.eeprom_size + 1, f);
	fclose(f);
	if (n != g.eeprom_size)
		sg_warn("EEPROM file '%s' has %s bytes, the MCU has %u; using the first %zu",
				g.eeprom_path, n > g.eeprom_size ? "more than" : "fewer", g.eeprom_size,
				n > g.eeprom_size ? (size_t)g.eeprom_size : n);
	if (n > g.eeprom_size)
		n = g.eeprom_size;
	if (n) {
		avr_eeprom_desc_t d = { .ee = buf, .offset = 0, .size = (uint32_t)n };
		avr_ioctl(g.avr, AVR_IOCTL_EEPROM_SET, &d);
	}
	free(buf);
}

static void sg_eeprom_check(void)
{
	if (memcmp(g.eeprom, g.eeprom_shadow, g.eeprom_size) == 0)
		return;
	memcpy(g.eeprom_shadow, g.eeprom, g.eeprom_size);
	sg_eeprom_save();
}

/* ------------------------------------------------------------------------------------------ */
/* reset */

/* An external reset (RESET pin): like the hardware, SRAM and EEPROM are kept, I/O registers
 * are cleared, and MCUSR keeps its old flags and gains EXTRF. */
static void sg_reset(void)
{
	uint16_t mcusr = g.avr->reset_flags.extrf.reg;
	uint8_t old = mcusr ? g.avr->data[mcusr] : 0;
	avr_reset(g.avr);
	if (mcusr)
		g.avr->data[mcusr] |= old;
	avr_regbit_set(g.avr, g.avr->reset_flags.extrf);
	g.avr->sleep = sg_sleep_hook;
	g.resets++;
	g.rx_next_cycle = g.avr->cycle;
	sg_arm_timers();
}

/* ------------------------------------------------------------------------------------------ */
/* pty */

static void sg_pty_open(void)
{
	int m = posix_openpt(O_RDWR | O_NOCTTY);
	if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0)
		sg_die(SG_EXIT_SYSTEM, "cannot create a pty: %s", strerror(errno));
	const char *name = ptsname(m);
	if (!name)
		sg_die(SG_EXIT_SYSTEM, "ptsname failed: %s", strerror(errno));
	snprintf(g.pty_path, sizeof g.pty_path, "%s", name);
	/* make the line raw (no echo, no line discipline) once, through a slave fd */
	int s = open(g.pty_path, O_RDWR | O_NOCTTY);
	if (s < 0)
		sg_die(SG_EXIT_SYSTEM, "cannot open pty slave '%s': %s", g.pty_path, strerror(errno));
	struct termios t;
	if (tcgetattr(s, &t) == 0) {
		cfmakeraw(&t);
		cfsetispeed(&t, B1000000);
		cfsetospeed(&t, B1000000);
		tcsetattr(s, TCSANOW, &t);
	}
	close(s);
	fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
	g.pty_master = m;
}

/* A pty master reports POLLHUP while no process has the slave open. */
static bool sg_pty_has_reader(void)
{
	struct pollfd p = { .fd = g.pty_master, .events = 0 };
	if (poll(&p, 1, 0) < 0)
		return g.pty_connected;
	return !(p.revents & (POLLHUP | POLLERR | POLLNVAL));
}

/* Follows the reader: a program opening the pty is like a host opening an Uno's port, whose
 * DTR pulse resets the board. The reset comes SG_OPEN_RESET_NS after the open, so that the
 * opener's own input flush (pyserial flushes at open) cannot eat the firmware's greeting;
 * until then the firmware's output is dropped and host bytes wait in the pty. */
static void sg_pty_update_connection(void)
{
	bool now = sg_pty_has_reader();
	if (now != g.pty_reader) {
		g.pty_reader = now;
		sg_ring_clear(&g.tx); /* bytes for a previous reader, or for nobody */
		g.open_reset_at_ns = 0;
		g.pty_connected = false;
		if (now) {
			g.pty_opens++;
			if (g.reset_on_open)
				g.open_reset_at_ns = sg_wall_ns() + SG_OPEN_RESET_NS;
			else
				g.pty_connected = true;
		}
	}
	if (g.open_reset_at_ns && sg_wall_ns() >= g.open_reset_at_ns) {
		g.open_reset_at_ns = 0;
		sg_ring_clear(&g.tx);
		sg_reset();
		g.pty_connected = true;
	}
}

static void sg_pty_read(void)
{
	uint8_t buf[4096];
	uint32_t room = sg_ring_free(&g.rx);
	if (!room)
		return;
	ssize_t n = read(g.pty_master, buf, room < sizeof buf ? room : sizeof buf);
	if (n <= 0)
		return; /* EAGAIN, or EIO when the reader left: sg_pty_update_connection sees it */
	for (ssize_t i = 0; i < n; i++)
		sg_ring_put(&g.rx, buf[i]);
	sg_rx_kick();
}

static void sg_pty_write(void)
{
	while (sg_ring_used(&g.tx)) {
		uint8_t *p;
		uint32_t len = sg_ring_span(&g.tx, &p);
		ssize_t n = write(g.pty_master, p, len);
		if (n <= 0)
			return;
		g.tx.tail += (uint32_t)n;
	}
}

/* At exit: give the reader up to 0.5 s to take what the firmware sent last. Closing the master
 * hangs the line up, and Linux then discards what the reader has not read yet. */
static void sg_pty_drain(void)
{
	if (!g.pty_connected || g.uart_tx_bytes == 0)
		return;
	int s = open(g.pty_path, O_RDWR | O_NOCTTY | O_NONBLOCK); /* only to ask FIONREAD */
	int64_t deadline = sg_wall_ns() + 500000000LL;
	while (sg_wall_ns() < deadline) {
		sg_pty_write();
		/* the pty moves data to the reader's side asynchronously: let it settle first */
		struct timespec ts = { .tv_sec = 0, .tv_nsec = 5000000 };
		nanosleep(&ts, NULL);
		int unread = 0;
		if (s < 0 || ioctl(s, FIONREAD, &unread) != 0)
			unread = 0;
		if (!sg_ring_used(&g.tx) && unread == 0)
			break;
	}
	if (s >= 0)
		close(s);
}

/* ------------------------------------------------------------------------------------------ */
/* stdin commands */

static void sg_print_stats(const char *exit_reason)
{
	uint64_t cycles = g.avr->cycle;
	uint64_t busy = cycles > g.sleep_cycles ? cycles - g.sleep_cycles : 0;
	printf("{\"ok\":true,\"cycles\":%" PRIu64 ",\"sim_time_s\":%.9f,\"busy_cycles\":%" PRIu64
			",\"isr_cycles\":%" PRIu64 ",\"sleep_cycles\":%" PRIu64 ",\"uart_tx_bytes\":%" PRIu64
			",\"uart_rx_bytes\":%" PRIu64 ",\"uart_tx_dropped\":%" PRIu64
			",\"uart_rx_pending\":%u,\"uart_rx_fifo_max\":%u,\"adc_conversions\":%" PRIu64
			",\"resets\":%" PRIu64 ",\"pty_opens\":%" PRIu64 ",\"pty_connected\":%s"
			",\"eeprom_saves\":%" PRIu64 ",\"wall_time_s\":%.6f,\"paced\":%s"
			",\"pace_slips\":%" PRIu64 ",\"pace_max_lag_s\":%.6f,\"freq_hz\":%u,\"input_mv\":%u",
			cycles, sg_sim_s(), busy, g.isr_cycles, g.sleep_cycles, g.uart_tx_bytes,
			g.uart_rx_bytes, g.uart_tx_dropped, sg_ring_used(&g.rx), g.uart_rx_fifo_max,
			g.adc_conversions, g.resets, g.pty_opens, g.pty_connected ? "true" : "false",
			g.eeprom_saves, (double)(sg_wall_ns() - g.start_wall_ns) / 1e9,
			g.unpaced ? "false" : "true", g.pace_slips, g.pace_max_lag_s, g.avr->frequency,
			sg_input_mv());
	if (exit_reason)
		printf(",\"exit\":\"%s\"", exit_reason);
	printf("}\n");
	fflush(stdout);
}

static void sg_reply_error(const char *msg, const char *cmd)
{
	printf("{\"ok\":false,\"error\":\"%s\",\"command\":\"", msg);
	for (const char *c = cmd; *c && c - cmd < 64; c++)
		putchar((*c == '"' || *c == '\\' || (unsigned char)*c < 0x20) ? '?' : *c);
	printf("\"}\n");
	fflush(stdout);
}

/* Returns true when the command asks the runner to stop. */
static bool sg_command(char *line)
{
	char *cmd = strtok(line, " \t\r");
	char *arg = strtok(NULL, " \t\r");
	char *extra = strtok(NULL, " \t\r");
	if (!cmd)
		return false; /* empty line: ignore */
	if (!strcmp(cmd, "mv")) {
		double v;
		if (!arg || extra || !sg_parse_double(arg, &v) || v < 0 || v > 65535) {
			sg_reply_error("usage: mv <millivolts 0..65535>", cmd);
			return false;
		}
		g.voltage_mv = (uint32_t)llround(v);
		g.wave_active = false; /* a live value replaces the waveform */
		printf("{\"ok\":true,\"mv\":%u}\n", g.voltage_mv);
	} else if (!strcmp(cmd, "reset") && !arg) {
		sg_reset();
		printf("{\"ok\":true,\"reset\":true,\"resets\":%" PRIu64 ",\"cycles\":%" PRIu64 "}\n",
				g.resets, (uint64_t)g.avr->cycle);
	} else if (!strcmp(cmd, "stats") && !arg) {
		sg_print_stats(NULL);
		return false;
	} else if (!strcmp(cmd, "eeprom") && !arg) {
		static const char hex[] = "0123456789abcdef";
		printf("{\"ok\":true,\"size\":%u,\"eeprom\":\"", g.eeprom_size);
		for (uint32_t i = 0; i < g.eeprom_size; i++) {
			putchar(hex[g.eeprom[i] >> 4]);
			putchar(hex[g.eeprom[i] & 15]);
		}
		printf("\"}\n");
	} else if (!strcmp(cmd, "quit") && !arg) {
		return true; /* answered by the final stats line */
	} else {
		sg_reply_error("unknown command; use mv <millivolts>, reset, stats, eeprom or quit", cmd);
		return false;
	}
	fflush(stdout);
	return false;
}

/* Returns true when a command or EOF asks the runner to stop. */
static bool sg_stdin_read(const char **why)
{
	char buf[1024];
	ssize_t n = read(STDIN_FILENO, buf, sizeof buf);
	if (n < 0)
		return false; /* EAGAIN/EINTR */
	if (n == 0) {
		g.stdin_open = false;
		if (g.exit_on_eof) {
			*why = "eof";
			return true;
		}
		return false;
	}
	for (ssize_t i = 0; i < n; i++) {
		char c = buf[i];
		if (c != '\n') {
			if (g.line_len < SG_LINE_MAX - 1)
				g.line[g.line_len++] = c;
			else
				g.line_overflow = true;
			continue;
		}
		g.line[g.line_len] = '\0';
		bool stop = false;
		if (g.line_overflow)
			sg_reply_error("line too long", "");
		else
			stop = sg_command(g.line);
		g.line_len = 0;
		g.line_overflow = false;
		if (stop) {
			*why = "quit";
			return true;
		}
	}
	return false;
}

/* ------------------------------------------------------------------------------------------ */
/* I/O service and pacing, called every SG_SLICE_US of simulated time */

/* Returns true when the runner must stop (*why says why). */
static bool sg_service(const char **why)
{
	sg_pty_update_connection();
	sg_uart_fix_frame_time();
	sg_eeprom_check();
	sg_arm_timers();
	for (;;) {
		int64_t timeout_ns = 0;
		if (!g.unpaced) {
			int64_t target = g.anchor_wall_ns + (int64_t)(sg_sim_ns() - g.anchor_sim_ns);
			int64_t now = sg_wall_ns();
			timeout_ns = target - now;
			if (timeout_ns < -SG_MAX_LAG_NS) {
				/* the host cannot keep up: give up the debt instead of racing */
				double lag = (double)-timeout_ns / 1e9;
				if (lag > g.pace_max_lag_s)
					g.pace_max_lag_s = lag;
				g.pace_slips++;
				g.anchor_wall_ns = now;
				g.anchor_sim_ns = sg_sim_ns();
			}
			if (timeout_ns < 0)
				timeout_ns = 0;
		}
		struct pollfd fds[2];
		int nfds = 0, i_stdin = -1, i_pty = -1;
		if (g.stdin_open) {
			fds[nfds] = (struct pollfd){ .fd = STDIN_FILENO, .events = POLLIN };
			i_stdin = nfds++;
		}
		if (g.pty_connected) {
			short ev = 0;
			if (sg_ring_free(&g.rx))
				ev |= POLLIN;
			if (sg_ring_used(&g.tx))
				ev |= POLLOUT;
			fds[nfds] = (struct pollfd){ .fd = g.pty_master, .events = ev };
			i_pty = nfds++;
		}
		struct timespec ts = { .tv_sec = timeout_ns / 1000000000LL,
				.tv_nsec = timeout_ns % 1000000000LL };
		int r = ppoll(fds, (nfds_t)nfds, &ts, NULL);
		if (g_signal) {
			*why = "signal";
			return true;
		}
		if (r > 0) {
			if (i_stdin >= 0 && (fds[i_stdin].revents & (POLLIN | POLLHUP | POLLERR))) {
				if (sg_stdin_read(why))
					return true;
			}
			if (i_pty >= 0) {
				short rev = fds[i_pty].revents;
				if (rev & POLLIN)
					sg_pty_read();
				if (rev & POLLOUT)
					sg_pty_write();
				if (rev & (POLLHUP | POLLERR))
					sg_pty_update_connection();
			}
		}
		if (timeout_ns == 0)
			return false;
		/* woken early by I/O: keep serving until the wall clock catches up */
	}
}

/* ------------------------------------------------------------------------------------------ */
/* setup */

enum { O_ELF = 256, O_MCU, O_FREQ, O_VCC, O_VOLT, O_WAVE, O_EEPROM, O_LOG, O_UNPACED,
	O_RUNFOR, O_EOF, O_NORESET };

/* Each option once: getopt's id (a character for the short ones), the long name, the argument's
 * name (NULL: none) and the --help line, so the help and the parser cannot drift apart. */
static const struct sg_option {
	int id;
	const char *name;
	const char *arg;
	const char *help;
} sg_options[] = {
	{ O_ELF, "elf", "FILE", "AVR ELF to run (required)" },
	{ O_MCU, "mcu", "NAME", "MCU (default: the ELF's .mmcu, else atmega328p)" },
	{ O_FREQ, "freq", "HZ", "clock (default: the ELF's .mmcu, else 16000000)" },
	{ O_VCC, "vcc-mv", "MV", "VCC = AVCC = AREF in millivolts (default 5000)" },
	{ O_VOLT, "voltage-mv", "MV", "constant ADC0 input in millivolts (default 0)" },
	{ O_WAVE, "waveform", "FILE", "ADC0 input from 't_seconds millivolts' lines (piecewise constant)" },
	{ O_EEPROM, "eeprom", "FILE", "load EEPROM at start, save it on every change and at exit" },
	{ O_LOG, "uart-log", "FILE", "also write every byte the firmware sends to FILE" },
	{ O_UNPACED, "unpaced", NULL, "run as fast as possible (default: paced to the wall clock)" },
	{ O_RUNFOR, "run-for", "SECONDS", "stop after this much simulated time, print final stats" },
	{ O_EOF, "exit-on-eof", NULL, "stop when stdin reaches EOF (default: keep running)" },
	{ O_NORESET, "no-reset-on-open", NULL, "do not reset the MCU when a program opens the pty" },
	{ 'v', "verbose", NULL, "more simavr log on stderr (repeat for more)" },
	{ 'h', "help", NULL, "this text" },
};
#define SG_OPTION_COUNT (sizeof sg_options / sizeof sg_options[0])

static void sg_usage(FILE *f)
{
	fputs("usage: sg_simavr --elf FILE [options]\n", f);
	for (size_t i = 0; i < SG_OPTION_COUNT; ++i) {
		const struct sg_option *o = &sg_options[i];
		char left[40];
		if (o->id < 256) /* the short ones take no argument */
			snprintf(left, sizeof left, "-%c, --%s", o->id, o->name);
		else
			snprintf(left, sizeof left, "--%s%s%s", o->name, o->arg ? " " : "",
					o->arg ? o->arg : "");
		fprintf(f, "  %-18s  %s\n", left, o->help);
	}
	fputs("stdout line 1 is the pty path. stdin commands (one JSON line answers each):\n"
		"  mv <millivolts> | reset | stats | eeprom | quit\n", f);
}

static void sg_parse_args(int argc, char **argv, bool *mcu_given, bool *freq_given)
{
	static struct option opts[SG_OPTION_COUNT + 1];
	for (size_t i = 0; i < SG_OPTION_COUNT; ++i)
		opts[i] = (struct option){ sg_options[i].name,
				sg_options[i].arg ? required_argument : no_argument, NULL, sg_options[i].id };
	g.mcu = "atmega328p";
	g.freq_hz = 16000000;
	g.vcc_mv = 5000;
	g.reset_on_open = true;
	bool volt_given = false;
	int c;
	while ((c = getopt_long(argc, argv, "vh", opts, NULL)) != -1) {
		switch (c) {
		case O_ELF: g.elf_path = optarg; break;
		case O_MCU: g.mcu = optarg; *mcu_given = true; break;
		case O_FREQ:
			if (!sg_parse_u32(optarg, &g.freq_hz) || g.freq_hz < 1000)
				sg_die(SG_EXIT_USAGE, "--freq wants a clock in Hz, got '%s'", optarg);
			*freq_given = true;
			break;
		case O_VCC:
			if (!sg_parse_u32(optarg, &g.vcc_mv) || g.vcc_mv == 0 || g.vcc_mv > 6000)
				sg_die(SG_EXIT_USAGE, "--vcc-mv wants 1..6000 mV, got '%s'", optarg);
			break;
		case O_VOLT:
			if (!sg_parse_u32(optarg, &g.voltage_mv) || g.voltage_mv > 65535)
				sg_die(SG_EXIT_USAGE, "--voltage-mv wants 0..65535 mV, got '%s'", optarg);
			volt_given = true;
			break;
		case O_WAVE: g.waveform_path = optarg; break;
		case O_EEPROM: g.eeprom_path = optarg; break;
		case O_LOG: g.uart_log_path = optarg; break;
		case O_UNPACED: g.unpaced = true; break;
		case O_RUNFOR:
			if (!sg_parse_double(optarg, &g.run_for_s) || g.run_for_s <= 0)
				sg_die(SG_EXIT_USAGE, "--run-for wants a positive number of seconds, got '%s'",
						optarg);
			break;
		case O_EOF: g.exit_on_eof = true; break;
		case O_NORESET: g.reset_on_open = false; break;
		case 'v': g.verbose++; break;
		case 'h': sg_usage(stdout); exit(0);
		default: sg_usage(stderr); exit(SG_EXIT_USAGE);
		}
	}
	if (optind < argc)
		sg_die(SG_EXIT_USAGE, "unexpected argument '%s' (see --help)", argv[optind]);
	if (!g.elf_path)
		sg_die(SG_EXIT_USAGE, "no firmware given: pass --elf PATH (see --help)");
	if (volt_given && g.waveform_path)
		sg_die(SG_EXIT_USAGE, "--voltage-mv and --waveform exclude each other");
}

static avr_uart_t *sg_find_uart0(avr_t *avr)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
			return (avr_uart_t *)io;
	return NULL;
}

static void sg_on_signal(int sig) { g_signal = sig; }

static void sg_setup(bool mcu_given, bool freq_given)
{
	static elf_firmware_t fw; /* large: keep it off the stack */
	sg_check_elf(g.elf_path);
	if (elf_read_firmware(g.elf_path, &fw) != 0)
		sg_die(SG_EXIT_USAGE, "simavr could not load ELF '%s'", g.elf_path);
	if (fw.flashsize == 0)
		sg_die(SG_EXIT_USAGE, "ELF '%s' has no code (.text is empty)", g.elf_path);
	if (!mcu_given && fw.mmcu[0])
		g.mcu = fw.mmcu;
	if (!freq_given && fw.frequency)
		g.freq_hz = fw.frequency;
	g.avr = avr_make_mcu_by_name(g.mcu);
	if (!g.avr)
		sg_die(SG_EXIT_USAGE, "simavr does not know the MCU '%s' (try atmega328p)", g.mcu);
	avr_init(g.avr);
	if (fw.flashbase + fw.flashsize > g.avr->flashend + 1)
		sg_die(SG_EXIT_USAGE, "ELF '%s' needs %u bytes of flash; the %s has %u",
				g.elf_path, fw.flashbase + fw.flashsize, g.mcu, g.avr->flashend + 1);
	fw.frequency = g.freq_hz;
	fw.vcc = fw.avcc = fw.aref = g.vcc_mv;
	avr_load_firmware(g.avr, &fw);
	g.avr->frequency = g.freq_hz;
	g.avr->vcc = g.avr->avcc = g.avr->aref = g.vcc_mv;
	g.avr->sleep = sg_sleep_hook;

	/* UART0: no console echo, no usleep while the firmware polls */
	uint32_t flags = 0;
	avr_ioctl(g.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(g.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	g.uart = sg_find_uart0(g.avr);
	g.irq_uart_in = avr_io_getirq(g.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_t *out = avr_io_getirq(g.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
	if (!g.uart || !g.irq_uart_in || !out)
		sg_die(SG_EXIT_USAGE, "the %s has no UART0", g.mcu);
	avr_irq_register_notify(out, sg_uart_out_hook, NULL);

	/* ADC0 */
	g.irq_adc0 = avr_io_getirq(g.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
	avr_irq_t *trig = avr_io_getirq(g.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER);
	if (!g.irq_adc0 || !trig)
		sg_die(SG_EXIT_USAGE, "the %s has no ADC", g.mcu);
	avr_irq_register_notify(trig, sg_adc_trigger_hook, NULL);
	if (g.waveform_path)
		sg_load_waveform(g.waveform_path);
	avr_raise_irq(g.irq_adc0, sg_input_mv());

	/* EEPROM */
	avr_eeprom_desc_t d = { .ee = NULL, .offset = 0, .size = 0 };
	avr_ioctl(g.avr, AVR_IOCTL_EEPROM_GET, &d);
	g.eeprom = d.ee;
	g.eeprom_size = g.avr->e2end + 1;
	if (!g.eeprom)
		sg_die(SG_EXIT_USAGE, "the %s has no EEPROM", g.mcu);
	if (g.eeprom_path)
		sg_eeprom_load();
	g.eeprom_shadow = malloc(g.eeprom_size);
	if (!g.eeprom_shadow)
		sg_die(SG_EXIT_SYSTEM, "out of memory");
	memcpy(g.eeprom_shadow, g.eeprom, g.eeprom_size);

	if (g.uart_log_path) {
		g.uart_log = fopen(g.uart_log_path, "wb");
		if (!g.uart_log)
			sg_die(SG_EXIT_USAGE, "cannot write UART log '%s': %s", g.uart_log_path,
					strerror(errno));
	}
	sg_ring_init(&g.tx, SG_TX_RING);
	sg_ring_init(&g.rx, SG_RX_RING);
	sg_pty_open();
	g.pty_reader = g.pty_connected = sg_pty_has_reader();
	sg_arm_timers();
}

int main(int argc, char **argv)
{
	bool mcu_given = false, freq_given = false;
	avr_global_logger_set(sg_logger);
	sg_parse_args(argc, argv, &mcu_given, &freq_given);
	sg_setup(mcu_given, freq_given);

	struct sigaction sa = { .sa_handler = sg_on_signal };
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGHUP, &sa, NULL);
	signal(SIGPIPE, SIG_IGN);
	prctl(PR_SET_TIMERSLACK, 1UL); /* sharper sleeps for pacing */

	g.stdin_open = true;
	fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
	printf("%s\n", g.pty_path);
	fflush(stdout);

	g.start_wall_ns = g.anchor_wall_ns = sg_wall_ns();
	g.anchor_sim_ns = sg_sim_ns();
	uint64_t run_end = g.run_for_s > 0
			? (uint64_t)llround(g.run_for_s * (double)g.avr->frequency) : UINT64_MAX;
	avr_cycle_count_t slice = avr_usec_to_cycles(g.avr, SG_SLICE_US);
	const char *why = NULL;
	int code = SG_EXIT_OK;
	while (!why) {
		avr_cycle_count_t until = g.avr->cycle + slice;
		if (until > run_end)
			until = run_end;
		int state = cpu_Running;
		while (g.avr->cycle < until) {
			avr_cycle_count_t c0 = g.avr->cycle;
			uint64_t s0 = g.sleep_cycles;
			bool i_clear = !g.avr->sreg[S_I];
			state = avr_run(g.avr);
			if (i_clear)
				g.isr_cycles += (g.avr->cycle - c0) - (g.sleep_cycles - s0);
			if (state == cpu_Done || state == cpu_Crashed)
				break;
		}
		if (state == cpu_Done) {
			why = "firmware_done"; /* cli(); sleep */
			break;
		}
		if (state == cpu_Crashed) {
			fprintf(stderr, "sg_simavr: error: the firmware crashed at PC 0x%04x, %.6f s\n",
					g.avr->pc, sg_sim_s());
			why = "crashed";
			code = SG_EXIT_CRASH;
			break;
		}
		if (sg_service(&why))
			break;
		if (g.avr->cycle >= run_end)
			why = "run_for";
	}
	/* flush what the firmware sent, then save and report */
	sg_pty_drain();
	sg_eeprom_check();
	if (g.eeprom_path && !g.eeprom_saves)
		sg_eeprom_save(); /* so a first run leaves the file behind */
	if (g.uart_log)
		fclose(g.uart_log);
	sg_print_stats(why);
	return code;
}
