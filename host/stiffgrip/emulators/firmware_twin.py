"""The Python twin of the force-board firmware: a pure, clocked DeviceCore (PROTOCOL.md section 3).

It speaks the wire protocol byte for byte and keeps the firmware's state machine: boot and
HELLO, a Timer1 sampler on an exact integer MCU cycle clock, every command, and EEPROM records
with version and CRC. This module keeps the clock, boot, the sampler and the heartbeat; the
other parts each have their own:

- `uart_line.UartLine`: bytes crossing the UART at baud/10 bytes per second, both ways;
- `twin_transmit.Transmitter`: the bounded control queue served before samples, the seq, and
  the transmit buffer (a UartLine bounded by the spec's tx_ring_bytes);
- `twin_receive.CommandReceiver`: received frames through the host's StreamDecoder, and the one
  reject-to-NACK table of the firmware's handle_byte;
- `twin_commands.CommandHandlers`: what each command does (the firmware's handle_command);
- `twin_records.BoardRecords`: settings and calibration, written to EEPROM and verified;
- `protocol.eeprom_records`: the record format and the calibration math;
- `stiffgrip.protocol.sampler`: the Timer1 period rule, as the spec and the firmware have it.

Time. `advance(now_s)` runs the MCU up to host time now_s. The MCU clock starts (cycle 0) at the
first `advance` after construction or `reset()`, which is when the board boots and sends HELLO.
Everything inside runs on integer CPU cycles (16 MHz); the UART runs on integer "baud-cycles"
(1/baud of a cycle), so no timing rounds off, however long the run.

Where the twin departs from a real AVR, on purpose: `loop()` takes no time, so the ISR ring and
the receive ring never overflow (`sample_overruns` and `rx_overflows` stay 0), and EEPROM writes
are instantaneous.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from stiffgrip.protocol import Codec, Frame, ProtocolSpec, load_spec, timer1_period_cycles
from stiffgrip.sim.force_sensor import SensorChain, adc_counts

from .twin_commands import U32_MASK, CommandHandlers, Tare
from .twin_receive import CommandReceiver
from .twin_records import BoardRecords
from .twin_transmit import Transmitter
from .uart_line import UartLine

UNLOCKED_MAX_RATE_HZ = 10_000  # the firmware's UNLOCK_RATE benchmark build
EEPROM_SIZE = 1024
RESET_POWER_ON = 1
RESET_EXTERNAL = 2
NEVER = math.inf
# A guard against float error when host seconds become cycles (0.001 * 16e6 = 15999.999...).
CYCLE_EPSILON = 1e-3

VoltageSource = Callable[[float], float]  # host time t_s -> millivolts at ADC0
ForceSource = Callable[[float], float]  # host time t_s -> newtons on the FlexiForce


def _as_source(value: float | Callable[[float], float]) -> Callable[[float], float]:
    if callable(value):
        return value
    constant = float(value)
    return lambda _t_s: constant


class FirmwareTwin(CommandHandlers):
    """The firmware as a DeviceCore: `receive(bytes)`, `advance(now_s) -> bytes`.

    voltage_source: millivolts at ADC0, a constant or a callable of host time t_s (seconds).
    force_source:   instead of a voltage, newtons on the FlexiForce (constant or callable of
                    t_s), turned into millivolts by `sensor` (a default SensorChain if None).
    eeprom:         the 1024-byte EEPROM; pass your own bytearray to keep it across twins and
                    resets (a new one is blank, all 0xFF).
    baud:           the baud the firmware is "built for": HELLO reports it, it caps SET_RATE
                    (the spec's max_rate_hz for it) and the modelled UART drains at baud/10 B/s.
    unlock_rate:    accept rates up to 10 kHz whatever the baud, like the firmware's
                    UNLOCK_RATE benchmark build (to drive the link past its ceiling).
    """

    def __init__(
        self,
        voltage_source: float | VoltageSource | None = None,
        *,
        force_source: float | ForceSource | None = None,
        sensor: SensorChain | None = None,
        eeprom: bytearray | None = None,
        baud: int | None = None,
        unlock_rate: bool = False,
        avcc_mv: int = 5000,
        control_queue_frames: int | None = None,
        tx_buffer_bytes: int | None = None,
        spec: ProtocolSpec | None = None,
    ) -> None:
        self.spec = spec or load_spec()
        # The MCU's clock and buffer sizes are the spec's ([sampler], [buffers]), as the
        # firmware's generated header has them; a test may shrink the buffers.
        self._f_cpu_hz = self.spec.sampler.f_cpu_hz
        self._cycles_per_us = self.spec.sampler.cycles_per_us
        self.codec = Codec(self.spec)
        if eeprom is None:
            eeprom = bytearray(b"\xff" * EEPROM_SIZE)
        if len(eeprom) != EEPROM_SIZE:
            raise ValueError(f"the EEPROM must be {EEPROM_SIZE} bytes, got {len(eeprom)}")
        self.eeprom = eeprom
        self._records = BoardRecords(self.codec, eeprom)
        self.baud = baud or self.spec.default_baud
        self.max_rate_hz = UNLOCKED_MAX_RATE_HZ if unlock_rate else self.spec.max_rate_hz(self.baud)
        # A baud too slow for the default rate boots at its own ceiling, as the firmware does
        # (SG_BOOT_RATE_HZ in sg_config.h).
        self.boot_rate_hz = min(self.spec.default_rate_hz, self.max_rate_hz)
        self.avcc_mv = avcc_mv
        self.control_queue_frames = (self.spec.control_queue_length
                                     if control_queue_frames is None else control_queue_frames)
        self.tx_buffer_bytes = (self.spec.tx_ring_bytes if tx_buffer_bytes is None
                                else tx_buffer_bytes)
        status = self.spec.message("STATUS")
        self._counter_names = tuple(
            f.name for f in status.fields
            if f.name not in ("uptime_ms", "sample_rate_hz", "streaming", "calibration_valid")
        )
        self._handlers = self._command_handlers()
        self._result_codes = {r.name: r.code for r in self.spec.results}
        self._source: VoltageSource = lambda _t_s: 0.0
        if voltage_source is not None and force_source is not None:
            raise ValueError("give a voltage source or a force source, not both")
        if force_source is not None:
            self.set_force_source(force_source, sensor)
        elif voltage_source is not None:
            self.set_voltage_source(voltage_source)
        else:
            self.set_force_source(0.0, sensor)
        self.reset(RESET_POWER_ON)

    # ------------------------------------------------------------------ the outside world
    def set_voltage_source(self, source: float | VoltageSource) -> None:
        """Millivolts at ADC0: a constant, or a callable of host time t_s (seconds)."""
        self._source = _as_source(source)

    def set_force_source(
        self, source: float | ForceSource, sensor: SensorChain | None = None
    ) -> None:
        """Newtons on the FlexiForce (constant or callable of t_s) through the analogue chain."""
        force = _as_source(source)
        chain = sensor or SensorChain()
        self._source = lambda t_s: chain.voltage_mv(t_s, force(t_s))

    def corrupt_next_eeprom_write(self) -> None:
        """Make the next verified EEPROM write (calibration, tare or settings) read back wrong."""
        self._records.corrupt_next_write()

    def reset(self, reset_cause: int = RESET_EXTERNAL, boot_delay_s: float = 0.0) -> None:
        """Reboot: RAM state is lost, the EEPROM is kept; HELLO (seq 0) at the next advance.

        boot_delay_s: time in the bootloader before the sketch starts, counted from the next
        advance; bytes received meanwhile are lost, as the bootloader eats them.
        """
        self._reset_cause = reset_cause
        self._boot_delay_s = boot_delay_s
        self._boot_at_s: float | None = None
        self._booted = False
        self._boot_s = 0.0
        self._cycle = 0
        self._counters = dict.fromkeys(self._counter_names, 0)
        self._tx = Transmitter(
            self.codec, UartLine(self.baud, self._f_cpu_hz, self.tx_buffer_bytes),
            self.control_queue_frames,
        )
        self._rx_bytes = bytearray()  # handed to receive(), not yet on the wire
        # Bytes handed to receive() arrive one byte time apart, as on the wire, so a burst from
        # the host is parsed (and answered) at the pace a real UART would deliver it.
        self._rx_line = UartLine(self.baud, self._f_cpu_hz)
        self._receiver = CommandReceiver(self.codec)
        self._tare: Tare | None = None
        self._pending_sample: tuple[int, int] | None = None
        # Until boot (the first advance) nothing is scheduled.
        self._next_sample: float = NEVER
        self._next_status: float = NEVER
        self._status_period_cycles = self.spec.status_period_ms * self._f_cpu_hz // 1000
        self._rate_hz = self.spec.default_rate_hz
        self._period_cycles = timer1_period_cycles(self._rate_hz, self.spec.sampler)
        self._streaming = False
        self._records.forget()

    # ------------------------------------------------------------------ read-only views
    @property
    def counters(self) -> dict[str, int]:
        """The STATUS counters (a copy)."""
        return dict(self._counters)

    @property
    def streaming(self) -> bool:
        return self._streaming

    @property
    def rate_hz(self) -> int:
        return self._rate_hz

    @property
    def period_cycles(self) -> int:
        return self._period_cycles

    @property
    def calibration(self) -> dict[str, Any] | None:
        """The calibration record in force (None when uncalibrated)."""
        calibration = self._records.calibration
        return dict(calibration) if calibration else None

    @property
    def mcu_cycles(self) -> int:
        return self._cycle

    # ------------------------------------------------------------------ DeviceCore
    def receive(self, data: bytes) -> None:
        self._rx_bytes += data

    def advance(self, now_s: float) -> bytes:
        if not self._booted:
            if self._boot_at_s is None:
                self._boot_at_s = now_s + self._boot_delay_s
            if now_s < self._boot_at_s:
                self._rx_bytes.clear()
                return b""
            self._boot(self._boot_at_s)
        target = max(self._cycle, int((now_s - self._boot_s) * self._f_cpu_hz + CYCLE_EPSILON))
        if self._rx_bytes:
            self._rx_line.put(bytes(self._rx_bytes), self._cycle)
            self._rx_bytes.clear()
        self._tx.serve(self._cycle)
        while True:
            frame_arrives = self._rx_line.crossed_cycle_of(0)  # a frame's delimiter
            next_event = min(
                self._next_sample, self._next_status, frame_arrives, self._tx.room_cycle()
            )
            if next_event > target:
                break
            self._cycle = int(next_event)
            self._run_events(frame_arrived=next_event == frame_arrives)
        self._cycle = target
        # Bytes already on board that hold no delimiter are parsed too, so the line stays short.
        arrived = self._rx_line.take_crossed(target)
        if arrived:
            self._receive_bytes(arrived)
        return self._tx.take_sent(target)

    def _run_events(self, frame_arrived: bool) -> None:
        """What loop() does at one cycle, in the firmware's order: a received frame, the
        sample (after any waiting control frame), then the heartbeat."""
        cycle = self._cycle
        if frame_arrived:
            self._receive_bytes(self._rx_line.take(self._rx_line.find(0) + 1))
        self._tx.serve(cycle)
        if cycle == self._next_sample:
            self._sample()
            self._tx.serve(cycle)
            if self._pending_sample is not None:
                self._send_sample()
        if cycle == self._next_status:
            self._next_status += self._status_period_cycles
            self._queue("STATUS", self._status_fields())
            self._tx.serve(cycle)

    # ------------------------------------------------------------------ boot
    def _boot(self, now_s: float) -> None:
        self._booted = True
        self._boot_s = now_s
        records = self._records
        records.load(self.spec.min_rate_hz, self.max_rate_hz, self.boot_rate_hz)
        self._rate_hz = records.settings["rate_hz"]
        self._streaming = bool(records.settings["stream_at_boot"])
        # A lone delimiter first, as the firmware sends: a host that saw half a frame before
        # the reset drops that part instead of gluing it to HELLO.
        self._tx.send_delimiter(self._cycle)
        self._queue("HELLO", self._hello_fields())
        self._next_status = self._status_period_cycles
        self._start_sampler(self._rate_hz)

    def _start_sampler(self, rate_hz: int) -> None:
        """Start Timer1 now: the first compare match is one period later."""
        self._period_cycles = timer1_period_cycles(rate_hz)
        self._next_sample = self._cycle + self._period_cycles

    # ------------------------------------------------------------------ sampler
    def _sample(self) -> None:
        """Timer1 compare match: one conversion of ADC0 at the scheduled instant."""
        cycle = self._next_sample
        self._next_sample += self._period_cycles
        counts = adc_counts(self._source(self._boot_s + cycle / self._f_cpu_hz), self.avcc_mv)
        counters = self._counters
        counters["samples_taken"] += 1
        if counts in (0, 1023):
            counters["adc_saturations"] += 1
        if self._tare is not None:
            self._tare_step(counts)
        if self._streaming:
            self._pending_sample = ((cycle // self._cycles_per_us) & U32_MASK, counts)

    def _send_sample(self) -> None:
        t_us, counts = self._pending_sample  # type: ignore[misc]
        self._pending_sample = None
        # Control frames go first: while one waits for room, samples are dropped.
        if not self._tx.send_sample(self._cycle, t_us, counts, self._records.force_mn[counts]):
            self._counters["samples_dropped_tx"] += 1

    def _queue(self, name: str, fields: dict[str, Any]) -> None:
        if not self._tx.queue(name, fields):
            self._counters["control_overflows"] += 1

    # ------------------------------------------------------------------ UART receive
    def _receive_bytes(self, data: bytes) -> None:
        for item in self._receiver.feed(data):
            if isinstance(item, Frame):
                self._counters["rx_frames_ok"] += 1
                self._handlers[item.name](item.seq, item.fields)
            else:
                self._counters["rx_frames_rejected"] += 1
                self._nack(item.command, item.seq, item.result)

    # ------------------------------------------------------------------ frames the board sends
    def _hello_fields(self) -> dict[str, Any]:
        major, minor, patch = self.spec.firmware_version
        return {
            "protocol_version": self.spec.version,
            "schema_hash": self.spec.schema_hash,
            "firmware_major": major,
            "firmware_minor": minor,
            "firmware_patch": patch,
            "board": self.spec.boards["twin"],
            "sample_rate_hz": self._rate_hz,
            "baud": self.baud,
            "streaming": int(self._streaming),
            "calibration_valid": int(self._records.calibration is not None),
            "calibration_crc": self._records.calibration_crc,
            "reset_cause": self._reset_cause,
        }

    def _status_fields(self) -> dict[str, Any]:
        fields: dict[str, Any] = {name: value & U32_MASK for name, value in self._counters.items()}
        fields.update(
            uptime_ms=(self._cycle * 1000 // self._f_cpu_hz) & U32_MASK,
            sample_rate_hz=self._rate_hz,
            streaming=int(self._streaming),
            calibration_valid=int(self._records.calibration is not None),
        )
        return fields
