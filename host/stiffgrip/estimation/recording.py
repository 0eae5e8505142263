"""A recording of a grasp session's raw streams, and its off-line replay through the pipeline.

Four streams, each a set of equal-length 1-D numpy arrays, times in seconds on one clock,
non-decreasing within the stream:

    force:    force_t_s, force_n                          (N)
    encoder:  encoder_t_s, encoder_theta_rad              (rad)
    camera:   camera_t_s, camera_p_px, camera_found       (px; found False: marker not found)
    commands: command_t_s, command_u_m                    (m, the jaw displacement commanded)

One channel per stream and one row per message, so a later MCAP session log (a topic per
stream) converts into this by collecting each topic's messages into arrays.

File format: `.npz` (numpy's zip of arrays, no pickles) with the arrays above plus `format`
(the string "stiffgrip.recording") and `format_version` (an integer, `FORMAT_VERSION`).
`load_recording` raises `RecordingError` for a missing, corrupt or foreign file, a missing
array, or another version.

`merged_events` yields the streams' events in time order. Ties (equal times) are broken by
stream, in the order commands, encoder, camera, force (a command at t moves the jaw that the
readings at t see), and within a stream by recording order; the sort is stable. The pipeline's
results do not depend on the tie order (a position update waits for the first later event).

`replay(recording, config)` runs `StiffnessPipeline` over the merged events and returns its
estimate streams; the same recording and config give bit-identical results.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np

from .change import ChangeAlarm
from .pipeline import PipelineConfig, PipelineCounts, PipelineUpdate, StiffnessPipeline
from .rls import EstimateNotReadyError

FORMAT = "stiffgrip.recording"
FORMAT_VERSION = 1

COMMAND, ENCODER, CAMERA, FORCE = "command", "encoder", "camera", "force"
STREAM_TIE_ORDER = (COMMAND, ENCODER, CAMERA, FORCE)

# stream -> its arrays (time first), as stored in the file.
STREAM_ARRAYS = {
    COMMAND: ("command_t_s", "command_u_m"),
    ENCODER: ("encoder_t_s", "encoder_theta_rad"),
    CAMERA: ("camera_t_s", "camera_p_px", "camera_found"),
    FORCE: ("force_t_s", "force_n"),
}


class RecordingError(ValueError):
    """A recording is malformed, or its file is missing, corrupt, foreign or of another version."""


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True, eq=False)
class Recording:
    """The raw streams of one session (see the module docstring); arrays are copied, read-only."""

    force_t_s: np.ndarray
    force_n: np.ndarray
    encoder_t_s: np.ndarray
    encoder_theta_rad: np.ndarray
    camera_t_s: np.ndarray
    camera_p_px: np.ndarray
    camera_found: np.ndarray
    command_t_s: np.ndarray
    command_u_m: np.ndarray

    def __post_init__(self) -> None:
        for stream, names in STREAM_ARRAYS.items():
            arrays = []
            for name in names:
                dtype = bool if name == "camera_found" else np.float64
                try:
                    array = np.array(getattr(self, name), dtype=dtype)
                except (TypeError, ValueError) as error:
                    raise RecordingError(f"{name}: not an array of numbers ({error})") from None
                if array.ndim != 1:
                    raise RecordingError(f"{name} must be 1-D, got shape {array.shape}")
                array.flags.writeable = False
                object.__setattr__(self, name, array)
                arrays.append(array)
            if any(len(a) != len(arrays[0]) for a in arrays):
                raise RecordingError(f"the {stream} stream's arrays differ in length: "
                                     + ", ".join(f"{n} {len(a)}" for n, a in zip(names, arrays,
                                                                                  strict=True)))
            t_s = arrays[0]
            if not np.all(np.isfinite(t_s)):
                raise RecordingError(f"{names[0]}[{int(np.argmin(np.isfinite(t_s)))}] is not a "
                                     "finite time")
            backwards = np.flatnonzero(np.diff(t_s) < 0)
            if len(backwards):
                k = int(backwards[0]) + 1
                raise RecordingError(f"{names[0]} goes back in time at index {k}: "
                                     f"{t_s[k - 1]!r} s then {t_s[k]!r} s")
        if not np.all(np.isfinite(self.command_u_m)):
            raise RecordingError("command_u_m holds a non-finite displacement")

    @classmethod
    def from_streams(cls, force: tuple = (), encoder: tuple = (), camera: tuple = (),
                     commands: tuple = ()) -> Recording:
        """Build from per-stream tuples of arrays, e.g. force=(t_s, force_n); a stream left
        out is empty."""
        arrays: dict[str, np.ndarray] = {}
        for stream, given in ((FORCE, force), (ENCODER, encoder), (CAMERA, camera),
                              (COMMAND, commands)):
            names = STREAM_ARRAYS[stream]
            if given and len(given) != len(names):
                raise RecordingError(f"the {stream} stream needs {len(names)} arrays "
                                     f"({', '.join(names)}), got {len(given)}")
            for k, name in enumerate(names):
                arrays[name] = given[k] if given else _empty()
        return cls(**arrays)

    @property
    def duration_s(self) -> float:
        """From the earliest to the latest event, s (0 for an empty recording)."""
        times = [t for t in (self.force_t_s, self.encoder_t_s, self.camera_t_s,
                             self.command_t_s) if len(t)]
        if not times:
            return 0.0
        return float(max(t[-1] for t in times) - min(t[0] for t in times))

    def __len__(self) -> int:
        """The number of events over all streams."""
        return (len(self.force_t_s) + len(self.encoder_t_s) + len(self.camera_t_s)
                + len(self.command_t_s))

    def equals(self, other: Recording) -> bool:
        """Every array identical (NaN equal to NaN)."""
        return all(np.array_equal(getattr(self, name), getattr(other, name), equal_nan=True)
                   for names in STREAM_ARRAYS.values() for name in names)

    # ------------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the recording to `path` (.npz, written as given); returns the path."""
        path = Path(path)
        arrays = {name: getattr(self, name) for names in STREAM_ARRAYS.values()
                  for name in names}
        with path.open("wb") as file:
            np.savez(file, format=np.array(FORMAT), format_version=np.array(FORMAT_VERSION),
                     **arrays)
        return path


def load_recording(path: str | Path) -> Recording:
    """Read a recording written by `Recording.save`; `RecordingError` says what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no recording at {path}: the file does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as error:
        raise RecordingError(f"{path} is not a readable .npz recording (corrupt or truncated?): "
                             f"{error}") from None
    if "format" not in contents or str(contents["format"]) != FORMAT:
        raise RecordingError(f"{path} is an .npz file but not a stiffgrip recording "
                             f"(no format = {FORMAT!r})")
    version = contents.get("format_version")
    if version is None or version.shape != () or int(version) != FORMAT_VERSION:
        found = None if version is None else version.tolist()
        raise RecordingError(f"{path} is recording format version {found}; this stiffgrip "
                             f"reads version {FORMAT_VERSION}")
    names = [name for names in STREAM_ARRAYS.values() for name in names]
    missing = [name for name in names if name not in contents]
    if missing:
        raise RecordingError(f"{path} lacks the array(s) {', '.join(missing)}")
    try:
        return Recording(**{name: contents[name] for name in names})
    except RecordingError as error:
        raise RecordingError(f"{path}: {error}") from None


# ---------------------------------------------------------------------------- merging
class Event(NamedTuple):
    """One event: its time (s), stream (COMMAND, ENCODER, CAMERA or FORCE) and value (u_m,
    theta_rad, p_px or None when the marker was not found, force_n)."""

    t_s: float
    stream: str
    value: float | None


def _merged_columns(recording: Recording) -> tuple[list[float], list[int], list[float]]:
    """All events' times, stream ranks (index in STREAM_TIE_ORDER) and values, in time order
    (ties by rank, then recording order: the sort is stable); a camera frame without the marker
    has the value NaN."""
    times = [recording.command_t_s, recording.encoder_t_s, recording.camera_t_s,
             recording.force_t_s]
    p_px = np.where(recording.camera_found, recording.camera_p_px, np.nan)
    values = [recording.command_u_m, recording.encoder_theta_rad, p_px, recording.force_n]
    all_t = np.concatenate(times)
    rank = np.concatenate([np.full(len(t), k) for k, t in enumerate(times)])
    all_values = np.concatenate(values)
    # lexsort is stable: the primary key is the last one (time), then the stream's rank.
    order = np.lexsort((rank, all_t))
    return all_t[order].tolist(), rank[order].tolist(), all_values[order].tolist()


def merged_events(recording: Recording) -> Iterator[Event]:
    """All events in time order; ties by STREAM_TIE_ORDER, then recording order (stable)."""
    found = recording.camera_found
    camera_index = 0
    for t_s, stream_rank, value in zip(*_merged_columns(recording), strict=True):
        stream = STREAM_TIE_ORDER[stream_rank]
        if stream == CAMERA:
            camera_index += 1  # frames keep their recording order within the stream
            if not found[camera_index - 1]:
                yield Event(t_s, stream, None)
                continue
        yield Event(t_s, stream, value)


def feed(pipeline: StiffnessPipeline, event: Event) -> PipelineUpdate | None:
    """Hand one event to the pipeline's matching `on_*` method."""
    if event.stream == FORCE:
        return pipeline.on_force(event.t_s, event.value)  # type: ignore[arg-type]
    if event.stream == ENCODER:
        return pipeline.on_encoder(event.t_s, event.value)  # type: ignore[arg-type]
    if event.stream == CAMERA:
        return pipeline.on_camera(event.t_s, event.value)
    return pipeline.on_command(event.t_s, event.value)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- replay
@dataclass(frozen=True, eq=False)
class ReplayResult:
    """The pipeline's estimate streams, one row per position update (arrays of equal length).

    t_s: update times, s; x_m, variance_m2: the jaw estimate (m, m^2); compression_m: x -
    x_contact, m (NaN before contact); force_n: the window's mean force, N (NaN: none);
    fitted: the row went to the fit; coefficients_si: the fit after the row, (rows, degree + 1),
    highest power first, N/m^k (NaN until ready); r_squared: its R^2 (NaN while undefined);
    g_lower, g_upper: the detector's CUSUM sums after the row, in residual sigmas (NaN while it
    learns its reference). alarms: every alarm; contact_t_s, contact_x_m: contact time (s) and
    jaw travel (m), None without contact; counts; pipeline: the pipeline in its final state
    (its fit, band and detector).
    """

    t_s: np.ndarray
    x_m: np.ndarray
    variance_m2: np.ndarray
    compression_m: np.ndarray
    force_n: np.ndarray
    fitted: np.ndarray
    coefficients_si: np.ndarray
    r_squared: np.ndarray
    g_lower: np.ndarray
    g_upper: np.ndarray
    alarms: tuple[ChangeAlarm, ...]
    contact_t_s: float | None
    contact_x_m: float | None
    counts: PipelineCounts
    pipeline: StiffnessPipeline

    STREAMS = ("t_s", "x_m", "variance_m2", "compression_m", "force_n", "fitted",
               "coefficients_si", "r_squared", "g_lower", "g_upper")


class _StreamCollector:
    """Accumulates one row per completed update."""

    def __init__(self, pipeline: StiffnessPipeline) -> None:
        self.pipeline = pipeline
        self.rows: list[tuple[float, ...]] = []
        self.coefficients: list[list[float]] = []
        rls = pipeline.rls.config
        self._to_si = [rls.x_scale_m ** -float(k) for k in range(rls.degree, -1, -1)]
        self._no_fit = [math.nan] * rls.parameters
        self._last_fit = self._no_fit
        self._last_r_squared = math.nan

    def add(self, update: PipelineUpdate | None) -> None:
        if update is None:
            return
        pipeline = self.pipeline
        rls = pipeline.rls
        if update.fitted and rls.ready:
            # Only a fitted row changes the fit: read it then, and carry it forward otherwise.
            self._last_fit = [c * s for c, s in zip(rls.theta_list(), self._to_si, strict=True)]
            try:
                self._last_r_squared = rls.r_squared
            except EstimateNotReadyError:
                self._last_r_squared = math.nan
        detector = pipeline.detector
        monitoring = detector.monitoring
        compression = update.compression_m
        estimate = update.estimate
        self.rows.append((
            update.t_s, estimate.x_m, estimate.variance_m2,
            math.nan if compression is None else compression,
            math.nan if update.force_n is None else update.force_n,
            float(update.fitted), self._last_r_squared,
            detector.cusum.g_lower if monitoring else math.nan,
            detector.cusum.g_upper if monitoring else math.nan,
        ))
        self.coefficients.append(self._last_fit)

    def result(self) -> ReplayResult:
        columns = (np.array(self.rows, dtype=np.float64).reshape(-1, 9).T)
        t_s, x_m, variance, compression, force, fitted, r_squared, g_lower, g_upper = columns
        pipeline = self.pipeline
        coefficients = (np.array(self.coefficients) if self.coefficients
                        else np.zeros((0, len(self._no_fit))))
        return ReplayResult(
            t_s=t_s, x_m=x_m, variance_m2=variance, compression_m=compression, force_n=force,
            fitted=fitted.astype(bool), coefficients_si=coefficients, r_squared=r_squared,
            g_lower=g_lower, g_upper=g_upper, alarms=pipeline.alarms,
            contact_t_s=pipeline.contact_t_s, contact_x_m=pipeline.contact_x_m,
            counts=pipeline.counts, pipeline=pipeline,
        )


class ReplayObserver(Protocol):
    """What a replay can tell as it goes (a session log records both): each event fed, with
    None for a frame without the marker, and each completed update."""

    def fed(self, stream: str, t_s: float, value: float | None) -> None: ...

    def update(self, update: PipelineUpdate, pipeline: StiffnessPipeline) -> None: ...


def replay(recording: Recording, pipeline_config: PipelineConfig | None = None,
           observer: ReplayObserver | None = None) -> ReplayResult:
    """Run a fresh `StiffnessPipeline` over the recording's events in time order; observer,
    if given, is told every event and every update."""
    pipeline = StiffnessPipeline(pipeline_config)
    collector = _StreamCollector(pipeline)
    add = collector.add
    if observer is None:
        # `feed` without the Event tuples: the handler by stream rank (STREAM_TIE_ORDER); a
        # frame without the marker comes as NaN, which `on_camera` counts as missing, as None.
        handlers = (pipeline.on_command, pipeline.on_encoder, pipeline.on_camera,
                    pipeline.on_force)
        for t_s, stream_rank, value in zip(*_merged_columns(recording), strict=True):
            update = handlers[stream_rank](t_s, value)
            if update is not None:
                add(update)
    else:
        for event in merged_events(recording):
            observer.fed(event.stream, event.t_s, event.value)
            update = feed(pipeline, event)
            if update is not None:
                add(update)
                observer.update(update, pipeline)
    last = pipeline.flush()
    add(last)
    if observer is not None and last is not None:
        observer.update(last, pipeline)
    return collector.result()
