"""Fault injection: the injector's ground truth, and the link's acceptance test under 1e-3
byte corruption and drop on the device-to-host stream."""

from __future__ import annotations

import random

import pytest

from link_helpers import ScriptedDevice
from stiffgrip.clock import SimulatedClock
from stiffgrip.emulators.faults import FaultInjectingTransport, FaultLog, FlakyPort
from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.link import ForceLink, PortUnavailable, TransportClosed
from stiffgrip.protocol import INT32_MIN, Codec, FrameRejected, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)
RATE = 1e-3
SECONDS = 20.0


def _random_stream(size: int, seed: int) -> bytes:
    rng = random.Random(seed)
    return bytes(rng.randrange(256) for _ in range(size))


def _replay(log: FaultLog, clean: bytes) -> bytes:
    """Apply the injector's log to the clean stream: must give exactly what the host read."""
    damaged = bytearray(clean)
    for offset, bit in zip(log.corrupted, log.flipped_bits, strict=True):
        damaged[offset] ^= 1 << bit
    for offset in sorted(log.dropped, reverse=True):
        del damaged[offset]
    return bytes(damaged)


def _read_all(transport: FaultInjectingTransport) -> bytes:
    device = transport.inner
    assert isinstance(device, ScriptedDevice)
    out = bytearray()
    while device.events:
        out += transport.read(1000, 0.01)
    return bytes(out)


def test_no_faults_at_rate_zero() -> None:
    clean = _random_stream(20_000, seed=1)
    clock = SimulatedClock()
    faulty = FaultInjectingTransport(ScriptedDevice(clock, [(0.0, clean)]), seed=3)
    assert _read_all(faulty) == clean
    assert faulty.log.damaged == set()


def test_the_log_is_exact_ground_truth_and_the_seed_repeats() -> None:
    clean = _random_stream(200_000, seed=2)

    def run(seed: int) -> tuple[bytes, FaultLog]:
        clock = SimulatedClock()
        device = ScriptedDevice(
            clock, [(i * 1e-3, clean[i : i + 700]) for i in range(0, len(clean), 700)]
        )
        faulty = FaultInjectingTransport(device, corrupt_rate=RATE, drop_rate=RATE, seed=seed)
        return _read_all(faulty), faulty.log

    output, log = run(seed=11)
    assert _replay(log, clean) == output
    # 200 000 bytes at 1e-3 each: 200 expected per kind; 5 sigma is about 70.
    assert 130 < len(log.corrupted) < 270 and 130 < len(log.dropped) < 270
    assert run(seed=11) == (output, log)
    assert run(seed=12)[0] != output


def test_vanish_and_flaky_port() -> None:
    clock = SimulatedClock()
    port = FlakyPort(lambda: ScriptedDevice(clock))
    first = port()
    port.unplug()
    with pytest.raises(TransportClosed):
        first.read(10, 0.01)
    with pytest.raises(PortUnavailable):
        port()
    port.come_back()
    assert not port().vanished


def _clean_frames(clean: bytes, damaged_offsets: set[int]) -> list[tuple[bytes, bool]]:
    """Split the clean stream into frames: (encoded bytes, damaged?). A frame is damaged when
    a fault hit its bytes, its delimiter, or the delimiter before it (that merges the two)."""
    frames = []
    previous_delimiter = -1
    position = clean.find(0)
    while position >= 0:
        span = range(previous_delimiter, position + 1)
        damaged = any(offset in damaged_offsets for offset in span)
        frames.append((clean[previous_delimiter + 1 : position], damaged))
        previous_delimiter = position
        position = clean.find(0, position + 1)
    return frames


def test_no_corrupted_sample_is_accepted_and_every_loss_is_counted() -> None:
    """Acceptance: 20 s of 1 kHz streaming from the twin, each device-to-host byte corrupted
    (one bit flipped) with p = 1e-3 and dropped with p = 1e-3, independently."""
    clock = SimulatedClock()
    twin = FirmwareTwin(force_source=lambda t_s: 5.0 + 4.0 * (t_s % 1.0))
    # A calibration makes force_mn vary with the counts, so a damaged value would show.
    twin_calibration = {
        "model": 1,
        "tare_counts": 3,
        "c0": 0.0,
        "c1": 0.01,
        "c2": 1e-6,
        "c3": 0.0,
        "sensor_id": 7,
        "created_unix": 0,
    }
    faulty = FaultInjectingTransport(
        InProcessTransport(twin, clock, step_s=1e-3),
        corrupt_rate=RATE,
        drop_rate=RATE,
        seed=20240611,
        keep_clean=True,
    )
    link = ForceLink(lambda: faulty, clock=clock, sleep=clock.advance, reconnect=False)
    link.open()
    link.set_calibration(_calibration(twin_calibration))
    accepted = []
    while clock.now() < SECONDS:
        link.poll(0.01)
        accepted += link.read_samples()
    link.close()

    # Ground truth: every frame the twin sent, and whether the injector touched it.
    frames = _clean_frames(bytes(faulty.log.clean), faulty.log.damaged)
    decoded = []
    for encoded, damaged in frames:
        if not encoded:
            continue  # the lone delimiter the firmware sends before its boot HELLO
        frame = CODEC.decode_encoded(encoded)
        assert not isinstance(frame, FrameRejected)
        decoded.append((frame, damaged))
    sent_samples = [(f.values, damaged) for f, damaged in decoded if f.name == "FORCE_SAMPLE"]
    damaged_samples = sum(damaged for _, damaged in sent_samples)
    assert damaged_samples > 300  # the test really exercises damage (about 2 x 16 x 20 000 x 1e-3)

    # 1. No corrupted sample is accepted: each accepted one is exactly an undamaged sent one,
    #    and every undamaged one from the first accepted on got through, in order.
    first_t_us = accepted[0].t_mcu_us
    expected = [
        values for values, damaged in sent_samples if not damaged and values[0] >= first_t_us
    ]
    got = [
        (s.t_mcu_us, s.raw_counts, INT32_MIN if s.force_n is None else round(s.force_n * 1000))
        for s in accepted
    ]
    assert got == [tuple(v) for v in expected]
    assert any(s.force_n is not None for s in accepted)

    # 2. Every lost sample is counted exactly: the damaged samples between the first and the
    #    last accepted one (the twin itself dropped none at 1 kHz).
    assert twin.counters["samples_dropped_tx"] == 0
    last_t_us = accepted[-1].t_mcu_us
    lost_between = sum(
        damaged for values, damaged in sent_samples if first_t_us < values[0] < last_t_us
    )
    assert link.stats.lost_samples == lost_between
    assert link.stats.samples_received == len(accepted)

    # 3. Lost frames: every damaged frame between the first and last undamaged ones.
    undamaged_indexes = [i for i, (_, damaged) in enumerate(decoded) if not damaged]
    first, last = undamaged_indexes[0], undamaged_indexes[-1]
    assert link.stats.lost_frames == sum(damaged for _, damaged in decoded[first : last + 1])
    # A damaged delimiter merges two frames into one reject; a bit flip to 0x00 splits one.
    assert 0 < link.stats.frames_rejected <= link.stats.lost_frames + len(faulty.log.corrupted)


def _calibration(fields: dict) -> object:
    from stiffgrip.link import Calibration

    models = {model_id: name for name, model_id in SPEC.calibration_models.items()}
    return Calibration.from_fields(fields, models)
