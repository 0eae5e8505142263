"""`stiffgrip emulate rig`: the simulated rig as a process of its own, and its parts.

The process: its rig config (loaded as any rig config), its ptys, its camera streams opened
by URL with OpenCV, its side channel (truth, fault scheduling), its stop. The parts, in
process: the camera stream's timing and freeze, the event scheduler, the fault specs.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from stiffgrip.clock import MonotonicClock, RigClock
from stiffgrip.devices.dynamixel.port import LowLatencyPortHandler
from stiffgrip.session.interfaces import SessionError
from stiffgrip.session.rigs.rig_config import load_rig_config
from stiffgrip.session.rigs.rig_process import RigProcess
from stiffgrip.session.rigs.simulation_channel import SimulationChannel
from stiffgrip.sim.rig_cameras import CameraView, stereo_views
from stiffgrip.sim.rig_faults import Fault, FaultSpecError, parse_fault
from stiffgrip.sim.rig_world import SimRigParams
from stiffgrip.simrig.bus_process import CELL_BYTES, AngleCell, BusState
from stiffgrip.simrig.camera_streams import CameraStream
from stiffgrip.simrig.rig import PTY_BUS_RETRIES
from stiffgrip.simrig.rig_files import CAMERA_TIMEOUT_S, WATCHDOG_GRACE_S
from stiffgrip.simrig.schedule import EventScheduler
from stiffgrip.vision.detection import RedBlobDetector
from stiffgrip.vision.sources import LiveCamera

CLI = [sys.executable, "-m", "stiffgrip.cli.main"]
FRAMES = 30
GUARD_S = 10.0  # a hang guard, not a timing bound


class _Rigs:
    """`stiffgrip emulate rig`, as a user starts it, shared by the module's tests; one that
    has died (its test fails for it) is started anew for the next test."""

    def __init__(self, tmp_path_factory: pytest.TempPathFactory) -> None:
        self.tmp_path_factory = tmp_path_factory
        self.process: subprocess.Popen[str] | None = None
        self.current: dict = {}

    def running(self) -> dict:
        if self.process is None or self.process.poll() is not None:
            folder = self.tmp_path_factory.mktemp("rig")
            self.process = subprocess.Popen([*CLI, "emulate", "rig", "--out", str(folder)],
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                            text=True, stdin=subprocess.DEVNULL)
            assert self.process.stdout is not None
            first_line = self.process.stdout.readline().strip()
            self.current = {"process": self.process, "first_line": first_line,
                            "folder": folder}
        return self.current

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            self.process.wait(timeout=GUARD_S)


@pytest.fixture(scope="module")
def rigs(tmp_path_factory) -> _Rigs:
    rigs = _Rigs(tmp_path_factory)
    yield rigs
    rigs.stop()


@pytest.fixture
def rig(rigs: _Rigs) -> dict:
    return rigs.running()


def test_its_first_line_is_a_rig_config_that_names_every_device(rig) -> None:
    path = Path(rig["first_line"])
    assert path == rig["folder"] / "rig.toml"
    config = load_rig_config(path)
    assert Path(config.force_port).exists() and Path(config.bus.port).exists()
    assert config.bus.latency_timer_ms == 20.0 and config.bus.retries == PTY_BUS_RETRIES == 23
    assert config.session.watchdog_grace_s == WATCHDOG_GRACE_S == 0.6  # a pty's late bytes
    assert config.session.camera_timeout_s == CAMERA_TIMEOUT_S == 1.0  # a busy camera process
    assert set(config.cameras) == {"front", "stereo_left", "stereo_right"}
    for camera in config.cameras.values():
        assert str(camera.source).startswith("http://127.0.0.1:")
        assert camera.latency_s == pytest.approx(0.06)
    assert config.cameras["front"].jaw_axis == (1.0, 0.0)
    assert config.stereo is not None and config.stereo.calibration.is_file()
    assert config.estimation is not None
    assert config.simulation_url is not None
    assert config.simulation_url.startswith("http://127.0.0.1:")


PING_5 = bytes([0xFF, 0xFF, 5, 2, 1, 0xF7])  # Protocol 1.0 PING to ID 5
STATUS_5 = bytes([0xFF, 0xFF, 5, 2, 0, 0xF8])  # its status packet: no error


def test_its_servos_answer_a_packet_sent_the_moment_the_port_opens(rig) -> None:
    """No connect race: a ping written the moment the port opens is answered. How soon is
    not this test's matter (a loaded machine's kernel can hold a pty's bytes back for
    hundreds of ms): it waits up to GUARD_S, which only stops a hang."""
    config = load_rig_config(rig["first_line"])
    for _ in range(20):
        port = LowLatencyPortHandler(config.bus.port, config.bus.latency_timer_ms)
        assert port.openPort() and port.setBaudRate(config.bus.baud)
        port.writePort(PING_5)
        reply, deadline = b"", time.monotonic() + GUARD_S
        while len(reply) < len(STATUS_5) and time.monotonic() < deadline:
            reply += port.readPort(len(STATUS_5) - len(reply))
        port.closePort()
        assert reply == STATUS_5


def test_its_front_camera_streams_the_marker_at_30_fps_by_url(rig) -> None:
    config = load_rig_config(rig["first_line"])
    front = config.cameras["front"]
    camera = LiveCamera(front.source, latency_s=front.latency_s)
    detector = RedBlobDetector()
    try:
        frames = [camera.read() for _ in range(FRAMES)]
    finally:
        camera.close()
    assert all(frame.image.shape == (480, 640, 3) for frame in frames)
    assert all(detector.detect(frame.image).found for frame in frames)
    period_s = float(np.mean(np.diff([frame.timestamp_s for frame in frames])))
    assert period_s == pytest.approx(1 / 30, rel=0.2)


def test_its_side_channel_gives_the_truth_and_takes_faults(rig) -> None:
    config = load_rig_config(rig["first_line"])
    channel = SimulationChannel(config.simulation_url, RigClock())
    score = channel.scoring()
    assert len(score.truth.t_s) > 100  # the board has been sampling since the rig started
    assert score.truth.target_m is not None and score.truth.target_m.shape == (3,)
    assert score.true_law is not None and score.true_law.degree == 3
    # A bad request is refused with the reason, and nothing of it is taken.
    request = urllib.request.Request(config.simulation_url + "/schedule",
                                     data=json.dumps([{"name": "meltdown",
                                                       "at_monotonic_s": 0}]).encode())
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(request, timeout=GUARD_S)
    assert refused.value.code == 400 and "unknown fault" in refused.value.read().decode()
    # The bus goes silent for 0.3 s from 0.2 s on, then answers again.
    clock = RigClock()
    channel = SimulationChannel(config.simulation_url, clock)
    scheduled = channel.schedule([Fault("bus_silence", 0.2, 0.3)])
    assert len(scheduled) == 1 and scheduled[0].startswith("bus_silence@")
    port = LowLatencyPortHandler(config.bus.port, config.bus.latency_timer_ms)
    assert port.openPort() and port.setBaudRate(config.bus.baud)
    handler = PacketHandler(1.0)
    try:
        answered = []
        while clock.now() < 1.0:
            answered.append((clock.now(), handler.ping(port, 5)[1] == COMM_SUCCESS))
            time.sleep(0.01)
    finally:
        port.closePort()
    during = [ok for t_s, ok in answered if 0.25 < t_s < 0.45]
    after = [ok for t_s, ok in answered if t_s > 0.6]
    assert during and not any(during)
    assert after and all(after)


def test_it_stops_on_sigint_and_removes_its_temporary_folder() -> None:
    process = subprocess.Popen([*CLI, "emulate", "rig", "--no-cameras"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               stdin=subprocess.DEVNULL)
    assert process.stdout is not None
    path = Path(process.stdout.readline().strip())
    config = load_rig_config(path)
    assert config.cameras == {} and config.target_position_m is not None
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=GUARD_S) == 0
    assert not path.parent.exists()


def test_a_rig_that_cannot_start_says_why() -> None:
    with pytest.raises(SessionError, match="camera-delay-ms"):
        RigProcess(0, "twin", "--camera-delay-ms", "5000")


# ------------------------------------------------------------------ the parts, in process
def _block_view() -> CameraView:
    left, _ = stereo_views(SimRigParams(), np.array([0.2, 0.1, 0.02]))
    return left


def test_a_stream_publishes_each_frame_its_delay_after_capture() -> None:
    clock = RigClock()
    stream = CameraStream(_block_view(), clock, fps=30, delay_s=0.08, static=True).start()
    try:
        ages_s = []
        sequence = 0
        while len(ages_s) < 10:
            frame = stream.next_frame(sequence, GUARD_S)
            assert frame is not None
            ages_s.append(clock.now() - frame.t_s)
            sequence = frame.sequence
    finally:
        stream.close()
    # Published 80 ms after capture (never before), and read at once.
    assert min(ages_s) >= 0.08
    assert np.median(ages_s) < 0.08 + 0.05


def test_a_frozen_stream_sends_nothing_then_resumes() -> None:
    clock = RigClock()
    stream = CameraStream(_block_view(), clock, fps=30, delay_s=0.0, static=True).start()
    try:
        first = stream.next_frame(0, GUARD_S)
        assert first is not None
        stream.freeze(0.5)
        frozen_from = clock.now()
        frames = []
        while clock.now() < frozen_from + 1.0:
            frame = stream.next_frame(frames[-1].sequence if frames else first.sequence, 0.1)
            if frame is not None:
                frames.append(frame)
        assert not [f for f in frames if frozen_from + 0.05 < f.t_s < frozen_from + 0.45]
        assert [f for f in frames if f.t_s > frozen_from + 0.55]
        assert stream.counters.frames_frozen >= 12
    finally:
        stream.close()


def test_the_scheduler_runs_events_in_time_order_and_logs_them() -> None:
    clock = RigClock()
    scheduler = EventScheduler(clock)
    ran: list[str] = []
    try:
        now = clock.now()
        scheduler.at(now + 0.2, "second", lambda: ran.append("second"))
        scheduler.at(now + 0.1, "first", lambda: ran.append("first"))
        scheduler.at(now + 0.15, "broken", lambda: 1 / 0)
        deadline = time.monotonic() + GUARD_S
        while len(scheduler.ran) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        scheduler.close()
    assert ran == ["first", "second"]
    assert [event.name for event in scheduler.ran] == ["first", "broken", "second"]
    assert "ZeroDivisionError" in scheduler.ran[1].error
    assert all(event.ran_s >= event.due_s for event in scheduler.ran)


@pytest.mark.parametrize(("text", "fault"), [
    ("force_unplug@7", Fault("force_unplug", 7.0)),
    ("bus_silence@6.5:0.4", Fault("bus_silence", 6.5, 0.4)),
    ("camera_freeze@8", Fault("camera_freeze", 8.0)),
    ("servo_power_loss@9:1", Fault("servo_power_loss", 9.0, 1.0)),
])
def test_fault_specs_parse(text: str, fault: Fault) -> None:
    assert parse_fault(text) == fault
    assert parse_fault(fault.text()) == fault


@pytest.mark.parametrize(("text", "message"), [
    ("force_unplug", "NAME@SECONDS"),
    ("meltdown@3", "unknown fault"),
    ("bus_silence@3", "needs a duration"),
    ("force_unplug@3:1", "for good"),
    ("camera_freeze@x", "must be numbers"),
    ("camera_freeze@nan", "0 or more"),
    ("camera_freeze@-1", "0 or more"),
    ("servo_power_loss@2:0", "positive"),
])
def test_bad_fault_specs_say_how_to_write_them(text: str, message: str) -> None:
    with pytest.raises(FaultSpecError, match=message):
        parse_fault(text)


def test_clocks_of_two_processes_agree_through_the_monotonic_clock() -> None:
    ours, theirs = RigClock(), RigClock(MonotonicClock().now() - 5.0)
    t_s = theirs.now()
    assert math.isclose(ours.from_monotonic(theirs.to_monotonic(t_s)), t_s - 5.0,
                        abs_tol=0.01)


def _state(k: int) -> BusState:
    """The k-th state the writer publishes: every word a function of k."""
    return BusState(float(k), tuple(2.0 * k + j for j in range(5)),
                    tuple((k + j) % 254 for j in range(5)), ("sponge", "rigid")[k % 2],
                    k % 2 == 0)


def _write_states(memory_name: str, count: int) -> None:
    memory = SharedMemory(name=memory_name)
    cell = AngleCell(memory)
    for k in range(1, count + 1):
        cell.write(_state(k))
    cell.release()
    memory.close()


def test_the_gripper_cell_is_never_read_torn_across_processes() -> None:
    """The bus process publishes the gripper's angle to the force board's without a lock:
    every state read is one that was written whole (a torn one once gave a 67 N spike)."""
    memory = SharedMemory(create=True, size=CELL_BYTES)
    memory.buf[:CELL_BYTES] = bytes(CELL_BYTES)
    cell = AngleCell(memory)
    writer = multiprocessing.get_context("spawn").Process(target=_write_states,
                                                           args=(memory.name, 300_000))
    try:
        writer.start()
        reads, last_t = 0, 0.0
        while writer.is_alive() or reads == 0:
            state = cell.read()
            if state is None:
                assert last_t == 0.0  # None only before the first write
                continue
            reads += 1
            assert state == _state(int(state.t_s))
            assert state.t_s >= last_t
            last_t = state.t_s
        writer.join(GUARD_S)
        assert reads > 1000 and cell.read() == _state(300_000)
    finally:
        cell.release()
        memory.close()
        memory.unlink()
