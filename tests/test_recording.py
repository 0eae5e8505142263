"""Recordings: validation, the .npz round trip and its errors, the merge order, replay
determinism."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from stiffgrip.estimation.pipeline import PipelineConfig
from stiffgrip.estimation.recording import (
    CAMERA,
    COMMAND,
    ENCODER,
    FORCE,
    FORMAT_VERSION,
    Recording,
    RecordingError,
    ReplayResult,
    load_recording,
    merged_events,
    replay,
)
from stiffgrip.estimation.stiffness import PAPER_EQ7
from stiffgrip.experiments import stiffness
from stiffgrip.sim.sponge import Sponge, SqueezeProfile
from stiffgrip.sim.squeeze_recording import SqueezeRates, simulate_squeeze_recording


@pytest.fixture(scope="module")
def recording() -> Recording:
    # A short squeeze at the rig's rates, with Gaussian force noise (fast to make).
    profile = SqueezeProfile(rest_s=0.2, approach_m=2e-4, squeeze_s=2.0, hold_s=0.1,
                             release_s=0.5)
    return simulate_squeeze_recording(Sponge(law=PAPER_EQ7), profile,
                                      stiffness.default_estimation(), seed=5,
                                      rates=SqueezeRates(), force_chain=False,
                                      camera_dropout_s=(1.0, 1.2)).recording


def small() -> Recording:
    return Recording.from_streams(
        force=([0.0, 0.01, 0.01], [0.0, 0.5, 0.6]),
        encoder=([0.01, 0.02], [0.3, 0.31]),
        camera=([0.01, 0.02], [300.0, np.nan], [True, False]),
        commands=([0.0, 0.01], [1e-4, 2e-4]),
    )


def test_the_npz_round_trip_keeps_every_array(recording: Recording, tmp_path: Path) -> None:
    path = recording.save(tmp_path / "session.rec")  # written as given, no .npz added
    assert path == tmp_path / "session.rec" and path.is_file()
    loaded = load_recording(path)
    assert loaded.equals(recording)
    assert loaded.camera_found.dtype == bool and not loaded.camera_found.all()
    assert len(loaded) == len(recording) and loaded.duration_s == recording.duration_s


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="does not exist"):
        load_recording(tmp_path / "nope.npz")


def test_a_corrupt_file_is_refused(recording: Recording, tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"\x00not a zip at all" * 50)
    with pytest.raises(RecordingError, match=r"not a readable \.npz recording"):
        load_recording(garbage)
    whole = recording.save(tmp_path / "whole.npz").read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(RecordingError, match="corrupt or truncated"):
        load_recording(truncated)


def test_a_foreign_or_other_version_file_is_refused(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, data=np.arange(3))
    with pytest.raises(RecordingError, match="not a stiffgrip recording"):
        load_recording(foreign)
    path = small().save(tmp_path / "v1.npz")
    with np.load(path) as data:
        contents = dict(data)
    contents["format_version"] = np.array(FORMAT_VERSION + 1)
    future = tmp_path / "future.npz"
    np.savez(future, **contents)
    with pytest.raises(RecordingError, match=f"version {FORMAT_VERSION + 1}; this stiffgrip "
                                             f"reads version {FORMAT_VERSION}"):
        load_recording(future)
    del contents["camera_found"]
    contents["format_version"] = np.array(FORMAT_VERSION)
    lacking = tmp_path / "lacking.npz"
    np.savez(lacking, **contents)
    with pytest.raises(RecordingError, match=r"lacks the array.*camera_found"):
        load_recording(lacking)


def test_a_pickled_array_is_not_loaded(tmp_path: Path) -> None:
    path = small().save(tmp_path / "ok.npz")
    with np.load(path) as data:
        contents = dict(data)
    contents["force_n"] = np.array([object(), 1, 2], dtype=object)
    sneaky = tmp_path / "sneaky.npz"
    np.savez(sneaky, **contents)
    with pytest.raises(RecordingError, match="not a readable"):
        load_recording(sneaky)


def test_malformed_streams_are_refused() -> None:
    with pytest.raises(RecordingError, match="force_t_s goes back in time at index 1"):
        Recording.from_streams(force=([0.2, 0.1], [0.0, 0.0]))
    with pytest.raises(RecordingError, match="encoder stream's arrays differ in length"):
        Recording.from_streams(encoder=([0.0, 0.1], [0.3]))
    with pytest.raises(RecordingError, match=r"camera_t_s\[1\] is not a finite time"):
        Recording.from_streams(camera=([0.0, np.nan], [1.0, 2.0], [True, True]))
    with pytest.raises(RecordingError, match="camera stream needs 3 arrays"):
        Recording.from_streams(camera=([0.0], [1.0]))
    with pytest.raises(RecordingError, match="must be 1-D"):
        Recording.from_streams(commands=(np.zeros((2, 2)), np.zeros((2, 2))))
    with pytest.raises(RecordingError, match="non-finite displacement"):
        Recording.from_streams(commands=([0.0], [np.inf]))


def test_the_merge_is_in_time_order_with_a_fixed_tie_order() -> None:
    events = list(merged_events(small()))
    assert [(e.t_s, e.stream) for e in events] == [
        (0.0, COMMAND), (0.0, FORCE),
        (0.01, COMMAND), (0.01, ENCODER), (0.01, CAMERA), (0.01, FORCE), (0.01, FORCE),
        (0.02, ENCODER), (0.02, CAMERA),
    ]
    forces_at_001 = [e.value for e in events if e.t_s == 0.01 and e.stream == FORCE]
    assert forces_at_001 == [0.5, 0.6]  # stable: recording order within a stream
    assert events[-1].value is None  # the marker was not found


def test_replay_is_deterministic(recording: Recording, tmp_path: Path) -> None:
    config = PipelineConfig(estimation=stiffness.default_estimation())
    first = replay(recording, config)
    second = replay(load_recording(recording.save(tmp_path / "r.npz")), config)
    for name in ReplayResult.STREAMS:
        a, b = getattr(first, name), getattr(second, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert first.counts == second.counts
    assert first.contact_t_s == second.contact_t_s and first.alarms == second.alarms
    rows = len(first.t_s)
    assert rows == first.counts.position_updates
    assert first.coefficients_si.shape == (rows, 4)
    assert np.isfinite(first.coefficients_si[-1]).all() and np.isfinite(first.r_squared[-1])
    assert first.counts.camera_missing == 6  # 0.2 s without the marker at 30 fps


def test_an_empty_recording_replays_to_nothing() -> None:
    result = replay(Recording.from_streams())
    assert len(result.t_s) == 0 and result.coefficients_si.shape == (0, 4)
    assert result.contact_t_s is None and result.counts.position_updates == 0


def test_the_zip_module_is_what_npz_uses(tmp_path: Path) -> None:
    # The format is plain numpy .npz: any zip reader lists one .npy per array.
    path = small().save(tmp_path / "plain.npz")
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    assert {"format.npy", "format_version.npy", "force_t_s.npy", "camera_found.npy"} <= names
