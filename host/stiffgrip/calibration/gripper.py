"""`calibrate gripper`: squeeze a rigid block and fit the gripper's own compliance k_g.

The procedure talks to three device interfaces, not to emulators, so the same code runs on
the rig and on `calibration.rigid_block` (which provides the same three objects):

- a `JawServo` (`devices.dynamixel.Gripper`): the encoder's jaw travel, goals in metres,
  `close_until(predicate)` and the torque limit;
- a `ForceProbe` (`LinkForceProbe` over a `link.ForceLink`): the mean force over a hold;
- optionally a `MarkerCamera` (`TrackedMarker`: a `vision.FrameSource` and `RedBlobTracker`):
  the jaw marker's pixel.

Steps (`run_squeeze`), SI throughout:
1. Set the torque limit, open to the open stop, read the unloaded force (the baseline that is
   subtracted from every later reading; refused if something already presses the sensor).
2. Go to `start_m` and close in `approach_step_m` steps (`close_until`) until the force
   exceeds `contact_force_n`. On the way, while nothing touches the jaw (x_jaw = x_motor),
   the camera's marker pixels and the encoder give eq. 2's scale, so the camera needs no
   prior calibration. No contact before the closed stop is refused.
3. Squeeze: raise the command step by step, each held for `settle_s` then measured over
   `hold_s` (encoder, force, camera). The step adapts to the measured force gain so that
   about `target_points` steps reach `force_limit_n`, whatever k_g is (a fixed step would
   give 3 points on a stiff gripper or 60 on a soft one). It stops at the force limit, at
   saturation (servo load at its torque limit, an overload, the force ADC at full scale), at
   the closed stop or after `max_steps`.
4. Release: open the jaw, always (also after an error).

`calibrate_gripper` runs it and fits (`gripper_fit.fit_gripper_compliance`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ..devices.dynamixel.errors import OverloadError
from ..devices.dynamixel.gripper import GripperState
from ..estimation.models import jaw_travel_per_count
from ..gripper_model import EncoderConfig, GripperConfig, angle_to_jaw
from ..vision.detection import RedBlobTracker
from ..vision.errors import CalibrationError
from ..vision.front_camera import along_axis_px, fit_front_camera, jaw_axis
from ..vision.sources import FrameSource
from .gripper_errors import NoContactError, SaturationError, SensorError
from .gripper_fit import (
    CameraScale,
    ComplianceFit,
    FitLimits,
    SqueezePoint,
    SqueezeRecord,
    fit_gripper_compliance,
)

ADC_FULL_SCALE_COUNTS = 1023


# ------------------------------------------------------------------------------ interfaces
class JawServo(Protocol):
    """What the procedure needs of the gripper servo (`devices.dynamixel.Gripper` has it)."""

    geometry: GripperConfig

    def read(self) -> GripperState: ...

    def move_to(self, x_m: float) -> None: ...

    def set_torque_limit(self, fraction: float) -> None: ...

    def close_until(self, predicate: Callable[[GripperState], bool], step_m: float = ...,
                    settle_s: float = ...) -> GripperState: ...


@dataclass(frozen=True)
class ForceWindow:
    """The force over one hold: mean and standard deviation (N), samples, the highest raw
    ADC reading (counts, for saturation)."""

    mean_n: float
    sigma_n: float
    samples: int
    max_raw_counts: int


class ForceProbe(Protocol):
    def measure(self, duration_s: float) -> ForceWindow:
        """Wait duration_s (s) and return the force over that time."""
        ...


class MarkerCamera(Protocol):
    def marker_uv_px(self) -> tuple[float, float] | None:
        """The jaw marker's pixel (u, v) in a fresh frame, or None when it is not found."""
        ...


# ------------------------------------------------------------------------------ adapters
class LinkForceProbe:
    """A `ForceProbe` over a `ForceLink`.

    wait(s) must let s seconds pass while the link keeps receiving: `time.sleep` with the
    link's reader thread running (hardware), or the simulated rig's pumping sleep. Samples
    queued before the hold (taken while the servo was still moving) are discarded.
    """

    def __init__(self, link: object, wait: Callable[[float], object],
                 timeout_s: float = 1.0) -> None:
        self.link = link
        self.wait = wait
        self.timeout_s = timeout_s

    def measure(self, duration_s: float) -> ForceWindow:
        self.link.read_samples()  # type: ignore[attr-defined]  # stale: before the hold
        self.wait(duration_s)
        samples = self.link.read_samples()  # type: ignore[attr-defined]
        if not samples:
            samples = self.link.read_samples(timeout_s=self.timeout_s)  # type: ignore[attr-defined]
        if not samples:
            raise SensorError(f"no force samples arrived in {duration_s + self.timeout_s:.1f} s: "
                              "is the force board connected and streaming?")
        forces = [s.force_n for s in samples]
        if any(f is None for f in forces):
            raise SensorError("the force board is uncalibrated (it sends raw counts only): "
                              "run `stiffgrip calibrate force` first")
        values = np.asarray(forces, dtype=float)
        return ForceWindow(float(values.mean()), float(values.std()), len(values),
                           max(s.raw_counts for s in samples))


class TrackedMarker:
    """A `MarkerCamera` from a frame source and the red-blob tracker.

    flush_frames: frames read and dropped first, because a webcam driver queues a few old
    frames and the procedure wants what the jaw looks like now (0 for a synthetic source).
    """

    def __init__(self, source: FrameSource, tracker: RedBlobTracker | None = None,
                 flush_frames: int = 0) -> None:
        self.source = source
        self.tracker = tracker or RedBlobTracker()
        self.flush_frames = flush_frames

    def marker_uv_px(self) -> tuple[float, float] | None:
        for _ in range(self.flush_frames):
            self.source.read()
        detection = self.tracker.update(self.source.read().image)
        return detection.uv_px if detection.found else None


# ------------------------------------------------------------------------------ the procedure
@dataclass(frozen=True)
class SqueezeSettings:
    """The procedure's knobs (SI).

    start_m: jaw travel to start the slow approach from (None: the open stop); put it a
    couple of cm before the block to save time, but keep >= 1 cm of approach for the camera.
    approach_step_m, approach_settle_s: the closing step and its settle; one step's bending
    is the force overshoot at contact (0.25 mm x 5000 N/m = 1.25 N).
    contact_force_n: contact is the first reading at least this far above the baseline.
    force_limit_n: stop squeezing here; torque_limit: the servo's cap (fraction of stall).
    target_points: squeeze steps wanted up to the force limit; max_step_m: the largest step.
    settle_s, hold_s: after each step, wait, then measure for this long.
    encoder_reads: encoder readings averaged per step; saturation_load: a |load| at this
    fraction of the torque limit counts as saturated; camera_every_m: approach spacing of
    camera frames; frames_per_point: camera frames per squeeze step.
    """

    start_m: float | None = None
    approach_step_m: float = 0.25e-3
    approach_settle_s: float = 0.03
    approach_window_s: float = 0.01
    contact_force_n: float = 0.3
    force_limit_n: float = 15.0
    torque_limit: float = 0.5
    target_points: int = 20
    max_step_m: float = 1e-3
    settle_s: float = 0.15
    hold_s: float = 0.1
    encoder_reads: int = 3
    saturation_load: float = 0.95
    max_steps: int = 60
    camera_every_m: float = 2e-3
    frames_per_point: int = 1
    open_settle_s: float = 0.8

    def __post_init__(self) -> None:
        if not 0.0 < self.contact_force_n < self.force_limit_n:
            raise ValueError(f"need 0 < contact force ({self.contact_force_n} N) < force "
                             f"limit ({self.force_limit_n} N)")
        if not 0.0 < self.torque_limit <= 1.0:
            raise ValueError(f"torque limit {self.torque_limit}: a fraction of stall in (0, 1]")
        if self.approach_step_m <= 0 or self.max_step_m <= 0 or self.target_points < 2:
            raise ValueError("steps must be positive and target_points at least 2")


@dataclass
class _Approach:
    """The close_until predicate: contact by force; records (x, marker) on the way."""

    force: ForceProbe
    camera: MarkerCamera | None
    settings: SqueezeSettings
    baseline_n: float
    touched: ForceWindow | None = None
    next_frame_m: float = -math.inf

    def __post_init__(self) -> None:
        self.x_m: list[float] = []
        self.uv_px: list[tuple[float, float]] = []

    def __call__(self, state: GripperState) -> bool:
        window = self.force.measure(self.settings.approach_window_s)
        if window.mean_n - self.baseline_n >= self.settings.contact_force_n:
            self.touched = window
            return True
        if self.camera is not None and state.x_m >= self.next_frame_m:
            uv = self.camera.marker_uv_px()
            if uv is not None:
                self.x_m.append(state.x_m)
                self.uv_px.append(uv)
            self.next_frame_m = state.x_m + self.settings.camera_every_m
        return False


def _measure_step(servo: JawServo, force: ForceProbe, camera: MarkerCamera | None,
                  settings: SqueezeSettings, command_m: float, baseline_n: float,
                  ) -> tuple[SqueezePoint, list[tuple[float, float]]]:
    """One held step: encoder mean, force window, camera frames, saturation."""
    try:
        window = force.measure(settings.hold_s)
        states = [servo.read() for _ in range(settings.encoder_reads)]
    except OverloadError as error:
        raise SaturationError(f"the gripper servo overloaded at a command of "
                              f"{command_m * 1e3:.2f} mm ({error}): lower the force limit "
                              "or raise the torque limit") from None
    load = max(abs(s.load) for s in states)
    saturated = ""
    if load >= settings.saturation_load * settings.torque_limit:
        saturated = (f"servo load {load:.2f} of stall is at its torque limit "
                     f"{settings.torque_limit:.2f}")
    elif window.max_raw_counts >= ADC_FULL_SCALE_COUNTS:
        saturated = "the force sensor's ADC is at full scale"
    uv = []
    if camera is not None:
        for _ in range(settings.frames_per_point):
            seen = camera.marker_uv_px()
            if seen is not None:
                uv.append(seen)
    point = SqueezePoint(command_m=command_m,
                         x_motor_m=float(np.mean([s.x_m for s in states])),
                         force_n=window.mean_n - baseline_n, force_sigma_n=window.sigma_n,
                         force_samples=window.samples, load=load, saturated=saturated)
    return point, uv


def _next_step(points: list[SqueezePoint], contact: tuple[float, float], step_m: float,
               settings: SqueezeSettings, min_step_m: float) -> float:
    """The next command step: the measured force gain (N per m of command) sets it so that
    target_points steps span the force limit; it never plans past 1.05x the limit."""
    command_before, force_before = contact if len(points) < 2 else (
        points[-2].command_m, points[-2].force_n)
    gain = (points[-1].force_n - force_before) / (points[-1].command_m - command_before)
    if gain <= 0:
        return min(2.0 * step_m, settings.max_step_m)
    step = settings.force_limit_n / settings.target_points / gain
    room = (1.05 * settings.force_limit_n - points[-1].force_n) / gain
    return float(np.clip(min(step, room), min_step_m, settings.max_step_m))


def run_squeeze(servo: JawServo, force: ForceProbe, camera: MarkerCamera | None,
                settings: SqueezeSettings, sleep: Callable[[float], object],
                encoder: EncoderConfig | None = None) -> SqueezeRecord:
    """Run the procedure (module doc) and return what it measured; the jaw ends open."""
    geometry = servo.geometry
    encoder = encoder or EncoderConfig()
    servo.set_torque_limit(settings.torque_limit)
    try:
        servo.move_to(geometry.travel_min_m)
        sleep(settings.open_settle_s)
        baseline = force.measure(settings.hold_s).mean_n
        if abs(baseline) >= settings.contact_force_n:
            raise SensorError(f"the force reads {baseline:.2f} N with the jaw open: nothing "
                              "may touch the sensor before the squeeze; tare the board")
        start = geometry.travel_min_m if settings.start_m is None else settings.start_m
        servo.move_to(start)
        sleep(settings.open_settle_s)
        approach = _Approach(force, camera, settings, baseline)
        state = servo.close_until(approach, settings.approach_step_m, settings.approach_settle_s)
        if approach.touched is None:
            raise NoContactError(
                f"no contact: the jaw closed to {state.x_m * 1e3:.1f} mm without the force "
                f"rising {settings.contact_force_n:g} N above its {baseline:.2f} N baseline. "
                "Is the block between the jaws and the force sensor on the jaw face?")
        command = float(angle_to_jaw(state.servo.goal_rad, geometry))
        contact = (command, approach.touched.mean_n - baseline)
        count_m = float(jaw_travel_per_count(state.x_m, geometry, encoder))
        min_step_m = 2.0 * count_m
        step, points, frames = min_step_m, [], []
        stop_reason = f"{settings.max_steps} steps without reaching the force limit"
        for _ in range(settings.max_steps):
            if command + step > geometry.travel_max_m:
                stop_reason = "the closed stop"
                break
            command += step
            servo.move_to(command)
            sleep(settings.settle_s)
            point, uv = _measure_step(servo, force, camera, settings, command, baseline)
            points.append(point)
            frames.append(uv)
            if point.saturated:
                stop_reason = f"saturation ({point.saturated})"
                break
            if point.force_n >= settings.force_limit_n:
                stop_reason = f"the force limit ({settings.force_limit_n:g} N)"
                break
            step = _next_step(points, contact, step, settings, min_step_m)
    finally:
        _release(servo, settings, sleep)
    points, approach_p, scale = _camera_view(approach, points, frames, count_m)
    return SqueezeRecord(contact_x_m=state.x_m, contact_force_n=contact[1],
                         points=tuple(points), count_m=count_m,
                         force_limit_n=settings.force_limit_n, stop_reason=stop_reason,
                         baseline_force_n=baseline, approach_x_m=tuple(approach.x_m),
                         approach_p_px=tuple(approach_p), camera_scale=scale)


def _release(servo: JawServo, settings: SqueezeSettings, sleep: Callable[[float], object],
             ) -> None:
    """Open the jaw whatever happened; rewriting the torque limit clears a latched overload."""
    try:
        servo.set_torque_limit(settings.torque_limit)
        servo.move_to(servo.geometry.travel_min_m)
        sleep(settings.open_settle_s)
    except Exception:  # the original error matters more than a failed release
        pass


def _camera_view(approach: _Approach, points: list[SqueezePoint],
                 frames: list[list[tuple[float, float]]], count_m: float,
                 ) -> tuple[list[SqueezePoint], list[float], CameraScale | None]:
    """The jaw axis and eq. 2's scale from the unloaded approach, and each point's pixel
    along that axis; no camera (or an approach it cannot fit) gives no camera view."""
    if len(approach.uv_px) < 2:
        return points, [], None
    axis = jaw_axis(approach.uv_px)
    approach_p = along_axis_px(approach.uv_px, axis)
    try:
        fit = fit_front_camera(approach.x_m, approach_p, min_travel_m=5e-3,
                               stall_tolerance_m=count_m)
    except CalibrationError:
        return points, [float(p) for p in approach_p], None
    scale = CameraScale(fit.model.f_over_d_px_per_m, fit.model.p0_px, fit.rms_px,
                        (float(axis[0]), float(axis[1])))
    seen = [replace(point, marker_px=float(np.mean(along_axis_px(uv, axis))) if uv else None)
            for point, uv in zip(points, frames, strict=True)]
    return seen, [float(p) for p in approach_p], scale


def calibrate_gripper(servo: JawServo, force: ForceProbe, camera: MarkerCamera | None,
                      sleep: Callable[[float], object],
                      settings: SqueezeSettings | None = None,
                      limits: FitLimits | None = None,
                      encoder: EncoderConfig | None = None,
                      ) -> tuple[SqueezeRecord, ComplianceFit]:
    """Squeeze and fit: the record and k_g. A `GripperCalibrationError` says why not."""
    record = run_squeeze(servo, force, camera, settings or SqueezeSettings(), sleep, encoder)
    return record, fit_gripper_compliance(record, limits)
