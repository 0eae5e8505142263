"""`StiffnessPipeline`: the on-line stiffness estimate a grasp session feeds, event by event.

    pipeline = StiffnessPipeline(PipelineConfig(...))
    pipeline.on_command(t_s, u_m)        # the jaw displacement a motor command produces, m
    pipeline.on_encoder(t_s, theta_rad)  # the gripper servo's angle, rad
    pipeline.on_camera(t_s, p_px)        # the marker's pixel, px; None: marker not found
    pipeline.on_force(t_s, force_n)      # the grasp force, N
    pipeline.flush()                     # end of the session: finish the last position update

Events must come in time order over all streams (equal times are allowed, in any order);
an earlier time raises `EventOrderError`. The streams are asynchronous (rig defaults: force
1 kHz, encoder 100 Hz, camera 30 fps).

Each event's way through it (position updates, contact, the fit) is in host/docs/estimation.md,
"The pipeline, event by event".
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..gripper_model import angle_to_jaw, pixel_to_jaw
from .change import ChangeAlarm, ChangeDetectorConfig, StiffnessChangeDetector
from .config import EstimationConfig
from .contact import ContactDetector
from .ekf import JawEstimate
from .estimators import JawEstimator, make_jaw_estimator
from .rls import CurveBand, RecursiveLeastSquares, RlsConfig
from .stiffness import StiffnessCurve

# Updates kept for x_contact: contact is confirmed about 20 ms after its time at the defaults
# (two or three updates at the rig's ~130 updates a second), longer when the force is noisy.
RECENT_UPDATES = 64


class PipelineConfigError(ValueError):
    """A `PipelineConfig` field has a wrong type or an out-of-range value; the message names it."""


class EventOrderError(ValueError):
    """An event is earlier than one already fed (or its time is not finite)."""


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the pipeline uses.

    estimation: the jaw estimator's config (geometry, sensors, filter kind and options).
    rls: the on-line fit of force against compression.
    detector: the change detector; its sample_rate_hz should be the position-update rate.
    contact_threshold_n, contact_samples: contact by a CUSUM of the force readings over
        the threshold (N), at contact_samples thresholds of evidence (contact.py).
    initial_sigma_m: the prior sigma of the jaw travel when the estimator starts from the
        first measurement, m.
    """

    estimation: EstimationConfig = field(default_factory=EstimationConfig.default)
    rls: RlsConfig = field(default_factory=RlsConfig)
    detector: ChangeDetectorConfig = field(default_factory=ChangeDetectorConfig)
    contact_threshold_n: float = 0.07
    contact_samples: int = 20
    initial_sigma_m: float = 1e-3

    def __post_init__(self) -> None:
        for name, kind in (("estimation", EstimationConfig), ("rls", RlsConfig),
                           ("detector", ChangeDetectorConfig)):
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise PipelineConfigError(f"PipelineConfig.{name} must be an instance of "
                                          f"{kind.__name__}, got {type(value).__name__}")
        for name in ("contact_threshold_n", "initial_sigma_m"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or value <= 0):
                raise PipelineConfigError(f"PipelineConfig.{name} = {value!r}: must be a "
                                          "finite number > 0")
        samples = self.contact_samples
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise PipelineConfigError(f"PipelineConfig.contact_samples = {samples!r}: must be "
                                      "an integer >= 1")


@dataclass
class PipelineCounts:
    """What the pipeline has seen and done (a snapshot from `StiffnessPipeline.counts`).

    commands, encoder_readings, camera_frames, force_readings: events received.
    encoder_missing: non-finite encoder readings; camera_missing: frames without the marker;
    force_invalid: non-finite force readings (all three are otherwise ignored).
    position_updates: estimator steps, of which encoder_only, camera_only and fused say which
    sensors they had; gated: steps where the NIS gate rejected a reading.
    fit_samples: samples fed to the RLS and the detector; updates_without_force: updates in
    contact not fed because no force reading fell in their window.
    """

    commands: int = 0
    encoder_readings: int = 0
    camera_frames: int = 0
    force_readings: int = 0
    encoder_missing: int = 0
    camera_missing: int = 0
    force_invalid: int = 0
    position_updates: int = 0
    encoder_only: int = 0
    camera_only: int = 0
    fused: int = 0
    gated: int = 0
    fit_samples: int = 0
    updates_without_force: int = 0


@dataclass(frozen=True)
class PipelineUpdate:
    """One completed position update.

    t_s: its time, s; estimate: the jaw estimate; force_n: the mean force of its window, N
    (None: no reading in it); force_samples: how many readings that mean holds;
    compression_m: x - x_contact, m (None before contact is confirmed); fitted: the sample went
    to the RLS and the detector; alarm: the detector's alarm at this sample, if any.
    """

    t_s: float
    estimate: JawEstimate
    force_n: float | None
    force_samples: int
    compression_m: float | None
    fitted: bool
    alarm: ChangeAlarm | None


def _finite(value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class StiffnessPipeline:
    """The on-line pipeline: jaw estimate, contact, compression, stiffness fit, change alarms.

    Each `on_*` call returns the `PipelineUpdate` that event completed (at most one), or None.
    """

    def __init__(self, config: PipelineConfig | None = None) -> None:
        self.config = config or PipelineConfig()
        self.estimator: JawEstimator | None = None
        self.contact = ContactDetector(self.config.contact_threshold_n,
                                       self.config.contact_samples)
        self.rls = RecursiveLeastSquares(self.config.rls)
        self.detector = StiffnessChangeDetector(self.config.detector)
        self.latest_estimate: JawEstimate | None = None
        self.latest_update_t_s: float | None = None
        self.compression_m: float | None = None
        self.contact_x_m: float | None = None
        self._counts = PipelineCounts()
        self._last_event_t_s = -math.inf
        # The open position update: its time and readings (None: no update open).
        self._pending_t_s: float | None = None
        self._pending_theta_rad: float | None = None
        self._pending_p_px: float | None = None
        self._command_sum_m = 0.0
        self._force_sum_n = 0.0
        self._force_samples = 0
        # The updates before contact, (t_s, x_m, force_n): contact is confirmed some force
        # readings after its time, and x_contact is the first update at or after that time
        # whose force reached the threshold (`_touched`).
        self._recent_updates: deque[tuple[float, float, float | None]] = deque(
            maxlen=RECENT_UPDATES)

    # ------------------------------------------------------------------------ events
    def on_command(self, t_s: float, u_m: float) -> PipelineUpdate | None:
        """A motor command at t_s (s) that moves the jaw by u_m (m, closing positive)."""
        if not math.isfinite(u_m):
            raise ValueError(f"command at t = {t_s} s: u_m = {u_m} must be finite")
        completed = self._advance(t_s)
        self._counts.commands += 1
        self._command_sum_m += float(u_m)
        return completed

    def on_encoder(self, t_s: float, theta_rad: float) -> PipelineUpdate | None:
        """The servo angle theta_rad (rad) read at t_s (s); a non-finite one counts as missing."""
        completed = self._advance(t_s)
        self._counts.encoder_readings += 1
        theta = _finite(theta_rad)
        if theta is None:
            self._counts.encoder_missing += 1
        else:
            self._pending_t_s, self._pending_theta_rad = float(t_s), theta
        return completed

    def on_camera(self, t_s: float, p_px: float | None) -> PipelineUpdate | None:
        """The marker pixel p_px (px) in the frame taken at t_s (s); None: marker not found."""
        completed = self._advance(t_s)
        self._counts.camera_frames += 1
        p = _finite(p_px)
        if p is None:
            self._counts.camera_missing += 1
        else:
            self._pending_t_s, self._pending_p_px = float(t_s), p
        return completed

    def on_force(self, t_s: float, force_n: float) -> PipelineUpdate | None:
        """The grasp force force_n (N) read at t_s (s); a non-finite one is counted and ignored."""
        # The 1 kHz stream: `_advance` and `_finite` are inlined here (the same checks).
        if not math.isfinite(t_s) or t_s < self._last_event_t_s:
            self._advance(t_s)  # raises EventOrderError
        self._last_event_t_s = t_s
        pending = self._pending_t_s
        completed = self._complete() if pending is not None and t_s > pending else None
        counts = self._counts
        counts.force_readings += 1
        force = None if force_n is None else float(force_n)
        if force is None or not math.isfinite(force):
            counts.force_invalid += 1
            return completed
        self._force_sum_n += force
        self._force_samples += 1
        contact = self.contact
        if contact.contact_t_s is not None:
            return completed  # contact is latched: the detector has nothing more to say
        if contact.update(float(t_s), force):
            # None: no such update yet; the next one that qualifies is x_contact.
            self.contact_x_m = next((x_m for update_t_s, x_m, force_n in self._recent_updates
                                     if self._touched(update_t_s, force_n)), None)
        return completed

    def flush(self) -> PipelineUpdate | None:
        """Complete the open position update (call at the end of a session or recording)."""
        return self._complete() if self._pending_t_s is not None else None

    # ------------------------------------------------------------------------ internals
    def _advance(self, t_s: float) -> PipelineUpdate | None:
        """Refuse an out-of-order time; complete the open update if t_s is past it."""
        if not math.isfinite(t_s):
            raise EventOrderError(f"event time t = {t_s} s must be finite")
        if t_s < self._last_event_t_s:
            raise EventOrderError(f"event at t = {t_s!r} s is earlier than the last one fed, "
                                  f"t = {self._last_event_t_s!r} s: feed events in time order "
                                  "(recording.merged_events merges recorded streams)")
        self._last_event_t_s = t_s
        if self._pending_t_s is not None and t_s > self._pending_t_s:
            return self._complete()
        return None

    def _touched(self, t_s: float, force_n: float | None) -> bool:
        """Whether an update at t_s (s) with mean force force_n (N) may fix x_contact: at or
        after the contact time, with its force at the threshold. Why the force too: the
        simulated servo moves the jaw in steps (about 50 ms apart, 75-150 um in the squeeze),
        and noise just before the touch can date contact a few ms early, before the step that
        met the object; the update then saw the jaw a step short of it (one good part of 170
        measured 151 um of compression too many)."""
        contact_t_s = self.contact.contact_t_s
        return (contact_t_s is not None and t_s >= contact_t_s and force_n is not None
                and force_n >= self.config.contact_threshold_n)

    def _initial_jaw_m(self, force_n: float | None) -> float:
        """Where the first measurement puts the jaw, in the estimator's motor frame, m.

        The estimator starts with no bend (deflection 0), so its state is the motor's position
        until the first force arrives; the camera sees the jaw, F/k_g short of the motor.
        """
        estimation = self.config.estimation
        if self._pending_theta_rad is not None:
            return float(angle_to_jaw(self._pending_theta_rad, estimation.gripper))
        x_m = float(pixel_to_jaw(self._pending_p_px, estimation.camera))
        if estimation.filter.compensate_compliance and force_n is not None:
            x_m += force_n / estimation.gripper.k_g_n_per_m
        return x_m

    def _complete(self) -> PipelineUpdate:
        t_s = self._pending_t_s
        assert t_s is not None
        theta, p = self._pending_theta_rad, self._pending_p_px
        samples = self._force_samples
        force_n = self._force_sum_n / samples if samples else None
        if self.estimator is None:
            self.estimator = make_jaw_estimator(self.config.estimation,
                                                self._initial_jaw_m(force_n),
                                                self.config.initial_sigma_m**2)
            self._command_sum_m = 0.0
        estimate = self.estimator.step(self._command_sum_m, theta_rad=theta, p_px=p,
                                       force_n=force_n)
        self._pending_t_s = self._pending_theta_rad = self._pending_p_px = None
        self._command_sum_m = self._force_sum_n = 0.0
        self._force_samples = 0

        counts = self._counts
        counts.position_updates += 1
        if theta is not None and p is not None:
            counts.fused += 1
        elif theta is not None:
            counts.encoder_only += 1
        else:
            counts.camera_only += 1
        counts.gated += estimate.gated
        self.latest_estimate = estimate
        self.latest_update_t_s = t_s

        fitted, alarm = False, None
        if not self.contact.in_contact:
            self._recent_updates.append((t_s, estimate.x_m, force_n))
        elif self.contact_x_m is None and self._touched(t_s, force_n):
            self.contact_x_m = estimate.x_m  # confirmed before an update fit to fix it
        if self.contact_x_m is not None:
            self.compression_m = estimate.x_m - self.contact_x_m
            if force_n is None:
                counts.updates_without_force += 1
            else:
                self.rls.update(self.compression_m, force_n)
                alarm = self.detector.update(t_s, self.compression_m, force_n)
                counts.fit_samples += 1
                fitted = True
        # Positional (t_s, estimate, force_n, force_samples, compression_m, fitted, alarm):
        # measurably cheaper for a frozen dataclass.
        return PipelineUpdate(t_s, estimate, force_n, samples, self.compression_m, fitted, alarm)

    # ------------------------------------------------------------------------ results
    @property
    def counts(self) -> PipelineCounts:
        """A snapshot of the counters."""
        return dataclasses.replace(self._counts)

    @property
    def in_contact(self) -> bool:
        return self.contact.in_contact

    @property
    def contact_t_s(self) -> float | None:
        """Time of the first reading of the run that confirmed contact, s (None: no contact)."""
        return self.contact.contact_t_s

    @property
    def fit_ready(self) -> bool:
        """True once the RLS has enough samples at distinct compressions for a curve."""
        return self.rls.ready

    def curve(self) -> StiffnessCurve:
        """The current stiffness curve (SI); `rls.EstimateNotReadyError` before `fit_ready`."""
        return self.rls.curve()

    @property
    def r_squared(self) -> float:
        """R^2 of the current fit on its forgetting-weighted samples (EstimateNotReadyError
        before the fit is ready or while the force has not varied)."""
        return self.rls.r_squared

    def band(self, x_m: ArrayLike) -> CurveBand:
        """The fitted force and its confidence band at compressions x_m (m)."""
        return self.rls.band(np.asarray(x_m, dtype=float))

    @property
    def alarms(self) -> tuple[ChangeAlarm, ...]:
        """The change detector's alarms so far, oldest first."""
        return tuple(self.detector.alarms)
