"""The session's MCAP log: what it records, that standard readers open it, and crash safety."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from log_checks import topics_without_messages
from stiffgrip.estimation.pipeline import StiffnessPipeline
from stiffgrip.estimation.recording import CAMERA, ENCODER, FORCE
from stiffgrip.kinematics import JOINT_NAMES
from stiffgrip.link.records import ForceSample
from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import FastSession, run_fast_session
from stiffgrip.session.machine import PHASES
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.record.csv_export import export_csv
from stiffgrip.session.record.log_reader import SessionLogError, read_session_log
from stiffgrip.session.record.session_log import (
    ARM_TOPIC,
    ESTIMATE_TOPIC,
    FORCE_TOPIC,
    GRIPPER_TOPIC,
    INPUT_TOPIC,
    PHASE_TOPIC,
    SCHEMAS,
    STOP_TOPIC,
    SessionLog,
    detection_topic,
    image_topic,
    open_session_log,
)


class Counting(SessionObserver):
    """Counts what the session reported, independently of the log."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self.stop_reason = ""

    def phase(self, t_s, phase):
        self.counts[PHASE_TOPIC] += 1

    def force(self, readings):
        self.counts[FORCE_TOPIC] += len(readings)

    def gripper(self, t_s, state):
        self.counts[GRIPPER_TOPIC] += 1

    def fed(self, stream, t_s, value):
        self.counts[INPUT_TOPIC] += 1

    def update(self, update, pipeline):
        self.counts[ESTIMATE_TOPIC] += 1

    def stop(self, t_s, reason, detail):
        self.counts[STOP_TOPIC] += 1
        self.stop_reason = reason


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FastSession, Counting,
                                                             SessionLog]:
    path = tmp_path_factory.mktemp("log") / "session.mcap"
    config = SessionConfig()
    counting = Counting()
    with open_session_log(path, {"seed": 0, "rig": "sim-fast"}, session_config=config) as log:
        session = run_fast_session(seed=0, config=config, observers=[log, counting])
    return path, session, counting, log


def test_every_stream_is_recorded(logged) -> None:
    path, session, counting, log = logged
    contents = read_session_log(path)
    assert not contents.truncated and contents.detail == ""
    assert contents.is_session_log
    for topic, count in counting.counts.items():
        assert len(contents.topic(topic)) == count > 0, topic
    assert [m.data["phase"] for m in contents.topic(PHASE_TOPIC)] == list(PHASES)
    assert contents.stop()["reason"] == counting.stop_reason == session.summary["stop_reason"]
    # Every force sample keeps its MCU timestamp and ADC reading; log_time is the rig's clock.
    first = contents.topic(FORCE_TOPIC)[0]
    assert first.data["t_mcu_us"] is not None and first.data["raw_counts"] is not None
    assert first.log_time_ns == round(first.data["t_s"] * 1e9)
    # The estimation's outputs: the EKF on every update, the RLS fit once it is ready, and
    # the last fit logged is the session's.
    estimates = [m.data for m in contents.topic(ESTIMATE_TOPIC)]
    assert all(e["x_m"] is not None and e["variance_m2"] > 0 for e in estimates)
    fits = [e["coefficients_cm_n"] for e in estimates if e["coefficients_cm_n"] is not None]
    assert fits[-1] == session.result.pipeline.curve().coefficients_cm_n
    assert sum(log.message_counts.values()) == sum(len(m) for m in contents.messages.values())


def test_every_declared_topic_carries_its_stream(logged) -> None:
    path, _session, _counting, _log = logged
    assert topics_without_messages(path) == []
    # /arm follows the arm through home, approach and retreat: it ends at home
    arm = read_session_log(path).topic(ARM_TOPIC)
    config = SessionConfig()
    assert len(arm) > 10 and arm[0].data["joint_names"] == list(JOINT_NAMES)
    assert np.allclose(arm[-1].data["joint_rad"], config.home_joint_rad,
                       atol=config.home_tolerance_rad)
    times = [m.data["t_s"] for m in arm]
    assert times == sorted(times)


def test_standard_mcap_reader_opens_it_with_json_schemas(logged) -> None:
    path, _session, _counting, log = logged
    with path.open("rb") as file:
        reader = make_reader(file)
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(log.message_counts.values())
        assert summary.statistics.chunk_count > 1  # small chunks, flushed as it ran
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        names = {m.name for m in reader.iter_metadata()}
    assert {"stiffgrip.session", "stiffgrip.estimation"} <= names


def test_payloads_match_their_schemas(logged) -> None:
    contents = read_session_log(logged[0])
    kinds = {"number": (int, float), "integer": (int,), "boolean": (bool,), "string": (str,),
             "array": (list,), "object": (dict,), "null": (type(None),)}
    for topic, (_name, schema) in SCHEMAS.items():
        properties = schema["properties"]
        for message in contents.topic(topic)[:50]:
            assert set(message.data) <= set(properties), topic
            for key, value in message.data.items():
                allowed = properties[key].get("type")
                if allowed is None:
                    continue
                allowed = [allowed] if isinstance(allowed, str) else allowed
                assert isinstance(value, tuple(t for a in allowed for t in kinds[a])), (topic,
                                                                                       key)


def test_estimation_input_and_settings_come_back_exactly(logged) -> None:
    path, session, _counting, _log = logged
    contents = read_session_log(path)
    assert contents.recording().equals(session.result.feed.recording())
    assert contents.pipeline_config() == SessionConfig().pipeline
    metadata = contents.metadata["stiffgrip.session"]
    assert metadata["seed"] == "0" and metadata["rig"] == "sim-fast"
    assert '"force_limit_n": 15.0' in metadata["session_config"]


def test_a_file_cut_anywhere_reads_back_its_complete_chunks(logged, tmp_path: Path) -> None:
    path, _session, _counting, _log = logged
    full = read_session_log(path)
    data = path.read_bytes()
    rng = np.random.default_rng(7)
    cuts = sorted({3, 8, 9, 100, *rng.integers(9, len(data) - 1, 10).tolist(),
                   len(data) - 1})
    previous = -1
    for cut in cuts:
        piece = tmp_path / f"cut-{cut}.mcap"
        piece.write_bytes(data[:cut])
        contents = read_session_log(piece)
        assert contents.truncated and contents.detail, cut
        assert contents.good_bytes <= cut and f"of {cut:,}" in contents.damage_report()
        total = 0
        for topic, messages in contents.messages.items():
            assert messages == full.topic(topic)[:len(messages)], (cut, topic)
            total += len(messages)
        assert total >= previous  # a longer prefix never reads fewer messages
        previous = total
    assert previous == sum(len(m) for m in full.messages.values())  # cut in the end magic
    empty = tmp_path / "cut-0.mcap"
    empty.write_bytes(b"")
    with pytest.raises(SessionLogError, match="is empty"):
        read_session_log(empty)


def test_zeros_after_the_magic_are_damage_found_at_once(logged, tmp_path: Path) -> None:
    """A sparse or wiped file: mcap's reader alone would skip its zeros 9 bytes at a time."""
    path, _session, _counting, _log = logged
    data = path.read_bytes()
    full = read_session_log(path)
    for keep in (8, len(data) // 2):
        sparse = tmp_path / f"sparse-{keep}.mcap"
        with sparse.open("wb") as file:
            file.write(data[:keep])
            file.truncate(300 * 2**20)  # 300 MB, a hole of zeros: no disk used
        contents = read_session_log(sparse)
        assert contents.truncated and "opcode 0x00" in contents.detail
        assert f"at byte {contents.good_bytes:,} of {300 * 2**20:,}" in contents.damage_report()
        for topic, messages in contents.messages.items():
            assert messages == full.topic(topic)[:len(messages)], (keep, topic)


def test_flushes_on_time_so_the_open_file_is_readable(tmp_path: Path) -> None:
    now = [0.0]
    path = tmp_path / "open.mcap"
    log = open_session_log(path, clock=lambda: now[0], flush_interval_s=1.0)
    try:
        for k in range(5):
            log.force([ForceSample(0, 0.001 * k, 0, 0.5)])
        assert read_session_log(path).topic(FORCE_TOPIC) == []  # still in the open chunk
        now[0] = 1.0
        log.force([ForceSample(0, 0.005, 0, 0.5)])  # due: this write ends the chunk and flushes
        contents = read_session_log(path)
        assert contents.truncated  # no footer yet
        assert len(contents.topic(FORCE_TOPIC)) == 6
    finally:
        log.close()
    assert not read_session_log(path).truncated


def test_the_background_flush_covers_a_quiet_session(tmp_path: Path) -> None:
    path = tmp_path / "quiet.mcap"
    with open_session_log(path, flush_interval_s=0.05) as log:
        log.force([ForceSample(0, 1.0, 0, 0.5)])
        deadline = time.monotonic() + 5.0  # a generous bound for a busy machine
        while not read_session_log(path).topic(FORCE_TOPIC) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(read_session_log(path).topic(FORCE_TOPIC)) == 1


def test_non_finite_and_missing_inputs_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "odd.mcap"
    with open_session_log(path) as log:
        log.fed(FORCE, 0.0, math.nan)
        log.fed(FORCE, 0.001, math.inf)
        log.fed(ENCODER, 0.001, 1.25)
        log.fed(CAMERA, 0.002, None)
        log.fed(CAMERA, 0.003, 330.5)
    recording = read_session_log(path).recording()
    assert np.isnan(recording.force_n[0]) and recording.force_n[1] == math.inf
    assert recording.encoder_theta_rad.tolist() == [1.25]
    assert recording.camera_found.tolist() == [False, True]
    assert recording.camera_p_px[1] == 330.5


def test_images_are_jpeg_compressed_images_and_export_as_files(tmp_path: Path) -> None:
    import cv2

    frame = np.zeros((48, 64, 3), np.uint8)
    cv2.circle(frame, (20, 30), 8, (0, 0, 255), -1)
    path = tmp_path / "images.mcap"
    with open_session_log(path, images=True) as log:
        log.detection(0.5, "front", (20.0, 30.0), frame)
        log.detection(0.6, "front", None, frame)
    contents = read_session_log(path)
    assert [m.data["found"] for m in contents.topic(detection_topic("front"))] == [True, False]
    assert contents.schema_names[image_topic("front")] == "foxglove.CompressedImage"
    image = contents.topic(image_topic("front"))[0].data
    assert image["format"] == "jpeg" and image["timestamp"] == {"sec": 0, "nsec": 500_000_000}
    written = export_csv(contents, tmp_path / "csv")
    with written[image_topic("front")].open(newline="") as file:
        rows = list(csv.DictReader(file))
    assert [row["file"] for row in rows] == ["camera_front_image/000000.jpeg",
                                             "camera_front_image/000001.jpeg"]
    assert "data" not in rows[0]
    decoded = cv2.imread(str(tmp_path / "csv" / rows[0]["file"]))
    assert decoded.shape == frame.shape
    assert decoded[30, 20, 2] > 200 and decoded[5, 5].max() < 40  # the red disc, the black


def test_without_images_no_frames_are_written(tmp_path: Path) -> None:
    path = tmp_path / "no-images.mcap"
    with open_session_log(path) as log:
        log.detection(0.5, "front", (20.0, 30.0), np.zeros((8, 8, 3), np.uint8))
    contents = read_session_log(path)
    assert image_topic("front") not in contents.messages
    assert len(contents.topic(detection_topic("front"))) == 1


def test_a_closed_log_ignores_late_hooks(tmp_path: Path) -> None:
    path = tmp_path / "closed.mcap"
    log = open_session_log(path)
    log.close()
    log.force([ForceSample(0, 0.0, 0, 1.0)])  # must not raise (nor write)
    log.close()
    assert read_session_log(path).messages == {}


def test_missing_and_foreign_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SessionLogError, match="does not exist"):
        read_session_log(tmp_path / "nothing.mcap")
    foreign = tmp_path / "notes.mcap"
    foreign.write_text("these are not the bytes you are looking for")
    with pytest.raises(SessionLogError, match="not an MCAP file"):
        read_session_log(foreign)


CHILD = """
import sys, time
from stiffgrip.estimation.recording import FORCE
from stiffgrip.link.records import ForceSample
from stiffgrip.session.record.session_log import open_session_log

log = open_session_log(sys.argv[1], {"test": "sigkill"})
print("logging", flush=True)
k = 0
while True:  # a 1 kHz force stream on the wall clock, until killed
    now = time.time()
    log.force([ForceSample(k, now, 100 + k % 7, 1.0)])
    log.fed(FORCE, now, 1.0)
    k += 1
    time.sleep(0.001)
"""


def test_sigkill_mid_session_leaves_a_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "logging", child.stderr.read()
        time.sleep(2.0)
        killed_at = time.time()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
    assert child.returncode == -signal.SIGKILL
    contents = read_session_log(path)
    assert contents.truncated
    force = [m.data["t_s"] for m in contents.topic(FORCE_TOPIC)]
    assert len(force) > 100
    # Everything up to within the one second of the kill is in the file.
    assert killed_at - 1.0 <= force[-1] <= killed_at
    assert contents.metadata["stiffgrip.session"]["test"] == "sigkill"
    assert len(contents.recording().force_t_s) == len(contents.topic(INPUT_TOPIC))


def test_settings_are_stored_when_given_or_at_the_first_estimate(tmp_path: Path) -> None:
    settings = dataclasses.replace(SessionConfig().pipeline, contact_samples=5,
                                   initial_sigma_m=2e-3)
    given = tmp_path / "given.mcap"
    with open_session_log(given, pipeline_config=settings):
        pass
    assert read_session_log(given).pipeline_config() == settings

    pipeline = StiffnessPipeline(settings)
    pipeline.on_encoder(0.0, 1.0)
    update = pipeline.on_encoder(0.01, 1.0)  # completes the first position update
    assert update is not None
    later = tmp_path / "later.mcap"
    with open_session_log(later) as log:
        assert read_session_log(later).pipeline_config() is None
        log.update(update, pipeline)
    contents = read_session_log(later)
    assert contents.pipeline_config() == settings
    assert contents.topic(ESTIMATE_TOPIC)[0].data["x_m"] == update.estimate.x_m
