"""ForceLink: handshake, commands, accounting, board resets, reconnects and the monitor CLI.

Most tests run in-process on a simulated clock (the firmware twin behind InProcessTransport, or
a scripted byte stream), so they are deterministic and fast; two use the twin behind a pty.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from link_helpers import ScriptedDevice, hello_frame, sample_frame
from stiffgrip.clock import SimulatedClock
from stiffgrip.emulators.faults import FlakyPort
from stiffgrip.emulators.firmware_twin import FirmwareTwin
from stiffgrip.emulators.firmware_twin_pty import open_twin_port
from stiffgrip.emulators.inprocess import InProcessTransport
from stiffgrip.link import (
    Calibration,
    CommandRefused,
    ForceLink,
    HandshakeTimeout,
    PortUnavailable,
    ProtocolMismatch,
    sample_period_us,
)
from stiffgrip.link_opening import open_link
from stiffgrip.protocol import INT32_MIN, Codec, load_spec

SPEC = load_spec()
CODEC = Codec(SPEC)
STEP_S = 1e-3  # the in-process transport's time step: fine enough for 1 kHz, and fast


def twin_link(
    twin: FirmwareTwin | None = None, **link_options: object
) -> tuple[ForceLink, FirmwareTwin, SimulatedClock]:
    clock = SimulatedClock()
    twin = twin or FirmwareTwin(force_source=2.0)
    link = ForceLink(
        lambda: InProcessTransport(twin, clock, step_s=STEP_S),
        clock=clock,
        sleep=clock.advance,
        **link_options,  # type: ignore[arg-type]
    )
    link.open()
    return link, twin, clock


def run_for(link: ForceLink, clock: SimulatedClock, seconds: float) -> None:
    end_s = clock.now() + seconds
    while clock.now() < end_s:
        link.poll(0.01)


def assert_schedule(times_us: list[int], period_us: float = 1000.0) -> None:
    steps = {b - a for a, b in itertools.pairwise(times_us)}
    assert steps == {period_us}, sorted(steps)[:5]


# ---------------------------------------------------------------------------- handshake
def test_open_waits_for_the_boot_hello_without_asking() -> None:
    clock = SimulatedClock()
    device = ScriptedDevice(clock, [(1.7, hello_frame(CODEC, seq=0))])
    link = ForceLink(lambda: device, clock=clock)
    info = link.open()
    assert info.board == "uno" and info.sample_rate_hz == 1000
    assert device.written == []  # no HELLO_REQUEST: the boot HELLO came within 2.5 s
    assert clock.now() == pytest.approx(1.7, abs=0.03)
    link.close()


def test_open_falls_back_to_hello_request_after_2_5_s() -> None:
    clock = SimulatedClock()

    def respond(frame: bytes) -> bytes:
        from cobs import cobs

        body = cobs.decode(frame[:-1])
        assert body[0] == SPEC.message("HELLO_REQUEST").id
        return CODEC.encode("ACK", 7, command=body[0], command_seq=body[1], value=0) + hello_frame(
            CODEC, seq=8
        )

    device = ScriptedDevice(clock, respond=respond)
    link = ForceLink(lambda: device, clock=clock)
    info = link.open()
    assert info.board == "uno"
    assert len(device.written) == 1
    assert clock.now() >= 2.5
    assert link.stats.board_resets == 0
    link.close()


def test_silent_board_is_a_handshake_timeout() -> None:
    clock = SimulatedClock()
    link = ForceLink(lambda: ScriptedDevice(clock), clock=clock, command_retries=1)
    with pytest.raises(HandshakeTimeout, match="HELLO"):
        link.open()
    assert link.closed


def test_protocol_mismatch_names_both_versions_and_hashes() -> None:
    clock = SimulatedClock()
    wrong = hello_frame(CODEC, protocol_version=SPEC.version + 1, schema_hash=0x12345678)
    link = ForceLink(lambda: ScriptedDevice(clock, [(0.1, wrong)]), clock=clock)
    with pytest.raises(ProtocolMismatch) as caught:
        link.open()
    message = str(caught.value)
    assert f"version {SPEC.version + 1}" in message and f"version {SPEC.version}" in message
    assert "0x12345678" in message and f"0x{SPEC.schema_hash:08x}" in message
    assert "reflash" in message and "update the host" in message


# ---------------------------------------------------------------------------- commands
def test_command_round_trips_against_the_twin() -> None:
    link, twin, clock = twin_link()
    assert link.board is not None and link.board.board == "twin"
    assert link.ping(b"hello") == 5
    assert link.hello().board == "twin"
    assert link.set_rate(3000) == pytest.approx(16e6 / twin.period_cycles, abs=1e-3)
    assert link.sample_rate_hz == pytest.approx(1e6 / sample_period_us(3000), rel=1e-6)
    link.stop_stream()
    assert not twin.streaming
    assert link.start_stream() == 3000
    link.reset_counters()
    assert link.get_calibration().valid is False

    calibration = Calibration(
        model="counts_polynomial",
        tare_counts=10,
        c0=0.0,
        c1=0.01,
        c2=0.0,
        c3=0.0,
        sensor_id=42,
        created_unix=1_700_000_000,
    )
    crc = link.set_calibration(calibration)
    stored = link.get_calibration()
    assert stored.valid and stored.crc == crc and stored.sensor_id == 42
    assert stored.model == "counts_polynomial" and stored.c1 == pytest.approx(0.01)
    tare = link.tare(samples=16)
    assert 0 <= tare <= 1023
    run_for(link, clock, 0.2)
    forces = [s.force_n for s in link.read_samples()[-10:]]
    assert all(f is not None for f in forces)
    link.clear_calibration()
    assert link.get_calibration().valid is False
    assert link.stats.lost_samples == 0 and link.stats.lost_frames == 0
    link.close()


def test_nack_raises_command_refused_with_the_spec_text() -> None:
    link, _twin, _clock = twin_link()
    with pytest.raises(CommandRefused) as caught:
        link.set_rate(SPEC.max_rate_hz(SPEC.default_baud) + 1)
    assert caught.value.result_name == "out_of_range"
    assert caught.value.result_text == SPEC.result("out_of_range").text
    with pytest.raises(CommandRefused, match="not_calibrated"):
        link.tare()
    link.close()


def test_commands_work_with_the_reader_thread_over_a_pty() -> None:
    with open_link("sim:firmware", sim_options={"force_n": 1.0}) as link:
        link.start()
        assert link.ping(b"abc") == 3
        assert link.set_rate(500) == pytest.approx(500.0)
        samples = link.read_samples(timeout_s=1.0)
        assert samples
        assert link.get_calibration().model == "none"
    assert link.closed


def test_open_link_names_the_simulated_ports_when_asked_for_an_unknown_one() -> None:
    with pytest.raises(PortUnavailable, match="sim:firmware, sim:simavr"):
        open_link("sim:nonsense")


def test_sync_makes_what_reached_the_port_readable_and_says_when_the_link_is_down() -> None:
    board = open_twin_port(force_n=1.0)
    with open_link(board.path) as link:
        link.start()
        link.read_samples(timeout_s=1.0)
        asked_s = time.monotonic()
        assert link.sync()
        # What the board sent before sync was asked is queued now (it samples at 1 kHz; the
        # bound is loose: the twin itself runs in a thread of this process).
        samples = link.read_samples()
        assert samples and samples[-1].t_host_s >= asked_s - 0.05
        # The board goes away: sync says so instead of waiting.
        board.close()
        deadline = time.monotonic() + 5.0
        while link.sync() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.sync()


def test_sync_in_poll_mode_reads_the_port_now() -> None:
    twin = FirmwareTwin(2500.0)
    transport = InProcessTransport(twin)
    link = ForceLink(lambda: transport, clock=transport.clock, sleep=transport.advance)
    link.open()
    link.read_samples()
    transport.advance(0.01)  # ten samples sit in the port
    assert link.read_samples() == []
    assert link.sync() and len(link.read_samples()) >= 9
    link.close()


# ---------------------------------------------------------------------------- accounting
def test_lost_frames_and_samples_are_counted_exactly_from_gaps() -> None:
    clock = SimulatedClock()
    events = [(0.0, hello_frame(CODEC, seq=0))]
    sent = []
    dropped_seqs = {5, 6, 7, 40}  # frames that never arrive
    start_us = (1 << 32) - 20_000  # and the u32 clock wraps in the middle
    for index in range(100):
        seq = (index + 1) & 0xFF
        t_us = start_us + 1000 * index
        if seq in dropped_seqs:
            continue
        sent.append(t_us)
        events.append((0.01 + index * 1e-3, sample_frame(CODEC, seq, t_us, force_mn=1500)))
    link = ForceLink(lambda: ScriptedDevice(clock, events), clock=clock)
    link.open()
    run_for(link, clock, 0.2)
    samples = link.read_samples()
    assert [s.t_mcu_us for s in samples] == sent  # unwrapped across the wrap
    assert all(s.force_n == pytest.approx(1.5) for s in samples)
    assert link.stats.lost_frames == 4
    assert link.stats.lost_samples == 4
    assert link.stats.samples_received == 96
    link.close()


def test_invalid_force_is_none() -> None:
    clock = SimulatedClock()
    events = [(0.0, hello_frame(CODEC)), (0.01, sample_frame(CODEC, 1, 5000, force_mn=INT32_MIN))]
    link = ForceLink(lambda: ScriptedDevice(clock, events), clock=clock)
    link.open()
    run_for(link, clock, 0.05)
    (sample,) = link.read_samples()
    assert sample.force_n is None and sample.raw_counts == 100
    link.close()


def test_samples_the_board_could_not_send_are_lost_samples() -> None:
    # 10 kHz at 1 Mbaud is past the link's ceiling: the twin drops samples, like the firmware.
    link, twin, clock = twin_link(FirmwareTwin(force_source=1.0, unlock_rate=True))
    link.set_rate(10_000)
    link.reset_counters()
    lost_at_reset = [link.stats.lost_samples]
    run_for(link, clock, 1.0)
    link.stop_stream()
    run_for(link, clock, 0.05)
    dropped_on_board = twin.counters["samples_dropped_tx"]
    assert dropped_on_board > 1000
    # Every sample the board took but could not send shows as a t_us gap. The board drops a
    # sample before framing it, so it costs no seq; the only slack is at the ends of the run
    # (drops after the last sample that got through are not visible yet).
    lost_before_reset = lost_at_reset[0]
    assert link.stats.lost_samples - lost_before_reset == pytest.approx(dropped_on_board, abs=2)
    assert link.stats.lost_frames == 0
    link.close()


def test_rate_changes_mid_stream_are_not_counted_as_losses() -> None:
    link, twin, clock = twin_link()
    run_for(link, clock, 0.3)
    for rate_hz in (2000, 500, 1000, 3000):
        assert link.set_rate(rate_hz) == pytest.approx(16e6 / twin.period_cycles, abs=1e-3)
        run_for(link, clock, 0.3)
    samples = link.read_samples()
    assert link.stats.lost_samples == twin.counters["samples_dropped_tx"] == 0
    assert link.stats.lost_frames == 0
    steps = {b.t_mcu_us - a.t_mcu_us for a, b in itertools.pairwise(samples)}
    assert {500, 1000, 2000} <= steps <= {333, 334, 500, 1000, 2000}
    link.close()


def test_host_queue_overflow_is_counted() -> None:
    link, _twin, clock = twin_link(queue_size=100)
    run_for(link, clock, 0.5)
    received = link.stats.samples_received
    assert len(link.read_samples()) == 100
    assert link.stats.queue_overflows == received - 100
    link.close()


def test_sample_queue_takes_in_order_across_batches_and_drops_the_oldest() -> None:
    from stiffgrip.link.sample_queue import SampleBatch, SampleQueue

    def batch(first: int, count: int) -> SampleBatch:
        times = list(range(first, first + count))
        return SampleBatch(times, (0, 10.0, 1e-6), [(t, t % 1024, t) for t in times])

    queue = SampleQueue(max_samples=10)
    assert queue.put(batch(0, 4)) == 0
    assert queue.put(batch(4, 4)) == 0
    assert [s.t_mcu_us for s in queue.take(3)] == [0, 1, 2]
    assert queue.put(batch(8, 6)) == 1  # 5 + 6 = 11 > 10: sample 3 goes
    taken = queue.take()
    assert [s.t_mcu_us for s in taken] == list(range(4, 14))
    assert taken[0].t_host_s == pytest.approx(10.000004) and taken[0].force_n == 0.004
    assert len(queue) == 0


def test_poll_mode_is_deterministic() -> None:
    def session() -> list[tuple]:
        link, _twin, clock = twin_link(FirmwareTwin(force_source=lambda t: 3.0 * t))
        link.set_rate(2000)
        run_for(link, clock, 0.3)
        result = [tuple(s) for s in link.read_samples()]
        link.close()
        return result

    assert session() == session()


# ---------------------------------------------------------------------------- resets, reconnects
def test_board_reset_mid_stream_is_counted_without_false_losses() -> None:
    link, twin, clock = twin_link()
    run_for(link, clock, 1.0)
    before = link.read_samples()
    twin.reset()
    run_for(link, clock, 1.0)
    after = link.read_samples()
    assert link.stats.board_resets == 1
    assert link.stats.lost_samples == 0 and link.stats.lost_frames == 0
    assert link.stats.rejects["empty"] == 0  # the boot delimiter is no fault
    assert after[0].t_mcu_us > before[-1].t_mcu_us  # unwrapped time stays monotonic
    assert_schedule([s.t_mcu_us for s in before])
    assert_schedule([s.t_mcu_us for s in after])
    assert after[-1].t_host_s == pytest.approx(clock.now(), abs=0.01)
    link.close()


@pytest.mark.parametrize("board_resets_on_open", [False, True])
def test_reconnect_after_the_port_vanishes_mid_stream(board_resets_on_open: bool) -> None:
    clock = SimulatedClock()
    twin = FirmwareTwin(force_source=2.0)
    outage_s = 1.5

    def come_back() -> None:
        twin.advance(clock.now())  # what the board sent while unplugged went nowhere
        if board_resets_on_open:
            twin.reset()  # an Arduino's DTR reset when the port reopens

    port = FlakyPort(lambda: InProcessTransport(twin, clock, step_s=STEP_S), on_come_back=come_back)
    unplugged_at: list[float] = []

    def sleep(seconds: float) -> None:
        clock.advance(seconds)
        if unplugged_at and clock.now() - unplugged_at[0] >= outage_s and port.refused_opens:
            port.come_back()

    link = ForceLink(port, clock=clock, sleep=sleep)
    link.open()
    run_for(link, clock, 1.0)
    received_before = link.stats.samples_received
    unplugged_at.append(clock.now())
    port.unplug()
    run_for(link, clock, 4.0)
    samples = link.read_samples()
    stats = link.stats
    assert stats.reconnects == 1
    assert port.refused_opens >= 1
    assert len(samples) == stats.samples_received > received_before  # none lost on our side
    times = [s.t_mcu_us for s in samples]
    assert times == sorted(times)
    if board_resets_on_open:
        assert stats.board_resets == 1
        assert stats.lost_samples == 0  # a new boot: its clock restarted, nothing to count
    else:
        assert stats.board_resets == 0
        # Every sample the board took while we were away is counted, exactly.
        expected_lost = (times[-1] - times[0]) // 1000 + 1 - len(times)
        assert expected_lost > 1000
        assert stats.lost_samples == expected_lost
    link.close()


def test_a_lost_boot_hello_still_counts_the_reset_from_the_clock() -> None:
    clock = SimulatedClock()
    events = [(0.0, hello_frame(CODEC, seq=0))]
    for index in range(50):
        events.append(
            (0.01 + index * 1e-3, sample_frame(CODEC, index + 1, 9_000_000 + 1000 * index))
        )
    for index in range(50):  # rebooted: seq and clock restart, and its HELLO was lost
        events.append((0.1 + index * 1e-3, sample_frame(CODEC, index + 1, 1_000 + 1000 * index)))
    link = ForceLink(lambda: ScriptedDevice(clock, events), clock=clock)
    link.open()
    run_for(link, clock, 0.3)
    times = [s.t_mcu_us for s in link.read_samples()]
    assert len(times) == 100 and times == sorted(times)
    assert link.stats.board_resets == 1
    assert link.stats.lost_samples == 0
    link.close()


def test_reconnect_with_the_reader_thread() -> None:
    import time

    clock = SimulatedClock()
    twin = FirmwareTwin(force_source=2.0)
    port = FlakyPort(
        lambda: InProcessTransport(twin, clock, step_s=STEP_S),
        on_come_back=lambda: twin.advance(clock.now()),
    )
    link = ForceLink(port, clock=clock, backoff_initial_s=0.01, backoff_max_s=0.05)
    link.open()
    link.start()
    try:
        time.sleep(0.1)
        port.unplug()
        time.sleep(0.2)
        port.come_back()
        deadline = time.monotonic() + 10.0
        while link.stats.reconnects == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.stats.reconnects == 1
        assert link.ping(b"back") == 4  # a command from the owner's thread
    finally:
        link.close()


def test_close_stops_the_emulator_and_is_idempotent() -> None:
    closed = []
    clock = SimulatedClock()
    device = ScriptedDevice(clock, [(0.0, hello_frame(CODEC))])
    link = ForceLink(lambda: device, clock=clock, on_close=lambda: closed.append(True))
    link.open()
    link.close()
    link.close()
    assert closed == [True] and device.closed


# ---------------------------------------------------------------------------- the CLI
def _cli(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    host = str(Path(__file__).resolve().parents[1] / "host")
    env["PYTHONPATH"] = host + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        [sys.executable, "-m", "stiffgrip.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=env,
        check=False,
    )


def test_monitor_json_end_to_end_on_the_simulated_firmware() -> None:
    result = _cli("monitor", "--port", "sim:firmware", "--json", "--count", "200")
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(lines) == 201
    samples, final = lines[:-1], lines[-1]
    assert set(samples[0]) == {"t_mcu_us", "t_host_s", "raw_counts", "force_n"}
    assert_schedule([s["t_mcu_us"] for s in samples])
    assert all(math.isfinite(s["t_host_s"]) for s in samples)
    stats = final["stats"]
    assert stats["lost_samples"] == 0 and stats["frames_rejected"] == 0
    assert stats["samples_received"] >= 200


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_monitor_ends_cleanly_on_ctrl_c_with_the_final_stats(signal_name: str) -> None:
    import signal
    import time

    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "host")
    process = subprocess.Popen(
        [sys.executable, "-m", "stiffgrip.cli.main", "monitor", "--port", "sim:firmware", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert process.stdout is not None
    first = process.stdout.readline()  # streaming has begun
    assert "t_mcu_us" in first
    time.sleep(0.2)
    process.send_signal(getattr(signal, signal_name))
    out, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    assert "Traceback" not in err
    final = json.loads(out.splitlines()[-1])
    assert final["stats"]["samples_received"] > 0


def test_monitor_reports_a_missing_port_without_a_traceback() -> None:
    result = _cli("monitor", "--port", "/dev/ttyNO_SUCH_PORT", "--count", "1")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "no serial device at /dev/ttyNO_SUCH_PORT" in result.stderr


# ---------------------------------------------------------------------------- serial transport
def test_serial_transport_maps_open_errors_to_advice() -> None:
    import errno

    from stiffgrip.link.serial_transport import _open_failure

    denied = _open_failure("/dev/ttyACM0", OSError(errno.EACCES, "Permission denied"))
    assert "dialout" in str(denied)
    missing = _open_failure("/dev/ttyACM9", OSError(errno.ENOENT, "No such file"))
    assert "plugged in" in str(missing)


def test_serial_transport_reports_an_unplug_as_transport_closed() -> None:
    import time

    from stiffgrip.emulators.firmware_twin_pty import open_twin_port
    from stiffgrip.link import SerialTransport, TransportClosed

    port = open_twin_port(force_n=1.0)
    transport = SerialTransport(port.path, 1_000_000)
    try:
        deadline = time.monotonic() + 5.0
        received = b""
        while len(received) < 64 and time.monotonic() < deadline:
            received += transport.read(4096, 0.05)
        assert len(received) >= 64
        port.close()  # the pty vanishes, like a USB unplug
        with pytest.raises(TransportClosed):
            for _ in range(100):
                transport.read(4096, 0.05)
    finally:
        transport.close()
        port.close()


def test_monitor_says_when_the_board_goes_and_exits_non_zero_without_it() -> None:
    """The board behind `monitor` dies 1 s in (its pty vanishes, as a pulled cable's port
    does): stderr says so at once, the status lines stop saying "link ok", and a run that
    ends without the board exits 1 with a one-line message."""
    import time

    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "host")
    board = subprocess.Popen(
        [sys.executable, "-m", "stiffgrip.cli.main", "emulate", "firmware", "--force-n", "5"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        assert board.stdout is not None
        port = board.stdout.readline().strip()
        monitor = subprocess.Popen(
            [sys.executable, "-m", "stiffgrip.cli.main", "monitor", "--port", port,
             "--seconds", "4"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        assert monitor.stdout is not None
        first = monitor.stdout.readline()  # the board is streaming
        time.sleep(0.5)
        board.kill()
        board.wait(timeout=10)
        rest, err = monitor.communicate(timeout=60)
        out = first + rest
    finally:
        board.kill()
    assert monitor.returncode == 1, out + err
    assert "Traceback" not in err
    assert f"the board's port {port} is gone" in err
    assert err.strip().splitlines()[-1].startswith("stiffgrip monitor: the board's port")
    status = [line for line in out.splitlines() if line.startswith("rate ")]
    assert any("link ok" in line for line in status)  # while the board was there
    assert "LOST (reconnecting)" in status[-1] and "rate -- Hz" in status[-1]
