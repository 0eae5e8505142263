"""The grasp session's state machine (phase 1: no locate/approach by PBVS yet).

    health -> home -> locate -> approach (PBVS) -> open -> close (until contact)
      -> squeeze (steps u_t) -> hold -> release

The close is fast (coarse contact); the squeeze opens by `backoff_m` and meets the object again
at its own slow pace, and only from there are the streams fed to the estimation.

Every tick (`SessionConfig.tick_s`) drains the force sensor, reads the gripper's encoder and
feeds both, with the commands, to the `StiffnessPipeline` (through `EventFeed`). Safety, from
the first closing step until the release:
- force limit: no squeeze step is taken that the last step's force rise says would pass the
  limit; a reading at or above it backs the jaw off one step and ends the squeeze;
- watchdog: no force sample for more than `watchdog_s` -> stop closing and open the gripper;
- a device failure -> open the gripper, and torque off everything if even that fails.
The gripper's torque is capped at `torque_limit` before it moves.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..estimation.pipeline import StiffnessPipeline
from ..estimation.recording import COMMAND, ENCODER, FORCE
from ..servoing import PositionBasedServo, ServoingError
from .config import SessionConfig
from .devices import DeviceHealth, Rig
from .feed import EventFeed
from .observer import SessionObserver, SessionObservers

PHASES = ("health", "home", "locate", "approach", "open", "close", "squeeze", "hold",
          "release")


class SessionError(RuntimeError):
    """The session cannot start or go on; the message says what is wrong and what to do."""


class _SafeStop(Exception):
    """Raised inside a phase to end the squeeze now; the reason goes to the summary."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


@dataclass
class SessionResult:
    """What a session did: stop_reason and its detail, the time of each phase (s), the
    health report, the largest force read (N), the pipeline, the event feed (its updates and
    recording), the force limit (N) and how far from the target the approach ended (m)."""

    stop_reason: str
    detail: str
    phase_durations_s: dict[str, float]
    health: list[DeviceHealth]
    max_force_n: float
    pipeline: StiffnessPipeline
    feed: EventFeed
    force_limit_n: float
    approach_error_m: float | None


class GraspSession:
    """One grasp on `rig`. `on_phase(name)` is called as each phase begins."""

    def __init__(self, rig: Rig, config: SessionConfig | None = None,
                 on_phase: Callable[[str], object] | None = None,
                 observers: list[SessionObserver] | None = None) -> None:
        self.rig = rig
        self.config = config or SessionConfig()
        self.on_phase = on_phase or (lambda _name: None)
        self.observers = SessionObservers(observers)
        self.pipeline = StiffnessPipeline(self.config.pipeline)
        self.feed = EventFeed(self.pipeline,
                              lambda update: self.observers.update(update, self.pipeline),
                              self.observers.fed)
        self._stop_request: tuple[str, str] | None = None
        self._durations: dict[str, float] = {}
        self._phase: str | None = None
        self._phase_start_s = 0.0
        self._target_m = 0.0
        self._last_force_t_s = -math.inf
        self._latest_force_n = 0.0
        self._max_force_n = 0.0
        self._guarded = False  # watchdog and force limit armed
        self._estimating = False  # streams go to the pipeline (and the recording)
        self.approach_error_m: float | None = None

    # ------------------------------------------------------------------ the run
    def request_stop(self, reason: str = "interrupted", detail: str = "stop requested") -> None:
        """Ask the session to stop safely at its next tick (safe from a signal handler or
        another thread): the squeeze ends, the gripper opens, the log closes normally."""
        self._stop_request = (reason, detail)

    def run(self) -> SessionResult:
        health = self._health()
        self._enter("home")
        self._home()
        self._enter("locate")
        goal = np.asarray(self.rig.locate_target(), dtype=float)
        self.observers.target(self.rig.clock.now(), goal, {"source": "rig"})
        self._enter("approach")
        self._approach(goal)
        self._enter("open")
        self.rig.gripper.set_torque_limit(self.config.torque_limit)
        self._open()
        reason, detail = "released", ""
        try:
            self._guarded = True
            self._enter("close")
            self._close_to_contact()
            self._enter("squeeze")
            self._back_off()
            reason, detail = self._squeeze()
            self._enter("hold")
            self._wait(self.config.hold_s)
        except _SafeStop as stop:
            reason, detail = stop.reason, str(stop)
        except Exception as error:  # any device failure mid-grasp ends in a safe stop
            reason, detail = "device_error", f"{type(error).__name__}: {error}"
        self._guarded = self._estimating = False
        # The estimation ends with the grasp: the release (the jaw leaving the sponge, force 0
        # at negative compression) is not the object's law and would bend the fit.
        self.feed.finish()
        self._enter("release")
        release_failure = self._release()
        if release_failure:
            detail = f"{detail}; {release_failure}" if detail else release_failure
        self._enter(None)
        self.observers.stop(self.rig.clock.now(), reason, detail)
        return SessionResult(reason, detail, dict(self._durations), health, self._max_force_n,
                             self.pipeline, self.feed, self.config.force_limit_n,
                             self.approach_error_m)

    # ------------------------------------------------------------------ phases
    def _enter(self, phase: str | None) -> None:
        now = self.rig.clock.now()
        if self._phase is not None:
            self._durations[self._phase] = now - self._phase_start_s
        self._phase, self._phase_start_s = phase, now
        if phase is not None:
            self.observers.phase(now, phase)
            self.on_phase(phase)

    def _health(self) -> list[DeviceHealth]:
        self._enter("health")
        report = list(self.rig.health())
        self.rig.force.read()  # drop what queued before the session
        self.rig.sleep(2 * self.config.watchdog_s)
        samples = self.rig.force.read()
        report.append(DeviceHealth("force stream", bool(samples),
                                   f"{len(samples)} samples in {2 * self.config.watchdog_s:g} s"))
        missing = [item for item in report if not item.ok]
        if missing:
            lines = "; ".join(f"{item.name}: {item.detail}" for item in missing)
            raise SessionError(f"health check failed ({len(missing)} of {len(report)} "
                               f"devices): {lines}")
        return report

    def _home(self) -> None:
        arm, home = self.rig.arm, np.asarray(self.config.home_joint_rad, dtype=float)
        arm.command_joint_angles(home)
        deadline = self.rig.clock.now() + self.config.home_timeout_s
        while True:
            error = float(np.max(np.abs(arm.read_joint_angles() - home)))
            if error <= self.config.home_tolerance_rad:
                return
            if self.rig.clock.now() >= deadline:
                raise SessionError(f"the arm did not reach home in "
                                   f"{self.config.home_timeout_s:g} s (off by "
                                   f"{math.degrees(error):.1f} deg)")
            self.rig.sleep(self.config.tick_s)

    def _approach(self, goal_m: np.ndarray) -> None:
        """PBVS (eq. 1) of the grasp point to goal_m (m, base frame)."""
        servo = PositionBasedServo(self.rig.arm, self.rig.arm_geometry, self.config.pbvs,
                                   self.rig.clock, self.rig.sleep)
        try:
            outcome = servo.run(goal_m)
        except ServoingError as error:
            raise SessionError(f"the approach failed: {error}") from None
        if not outcome.converged:
            raise SessionError(f"the approach did not converge in {outcome.iterations} steps "
                               f"({outcome.final_error_m * 1000:.1f} mm short of the target)")
        self.approach_error_m = outcome.final_error_m

    def _open(self) -> None:
        """Open fully and wait for it; raise SessionError if it does not get there."""
        g = self.rig.gripper.geometry
        self.rig.gripper.move_to(g.travel_min_m)
        self._target_m = g.travel_min_m
        deadline = self.rig.clock.now() + self.config.open_timeout_s
        while self.rig.clock.now() < deadline:
            self._tick()
            state = self.rig.gripper.read()
            if not state.servo.moving and state.x_m <= g.travel_min_m + self.config.approach_step_m:
                return
        raise SessionError(f"the gripper did not open in {self.config.open_timeout_s:g} s")

    def _close_to_contact(self) -> None:
        g = self.rig.gripper.geometry
        while self._latest_force_n < self.config.contact_force_n:
            if self._target_m >= g.travel_max_m:
                raise _SafeStop("no_contact", "the jaws closed fully without touching anything")
            self._step(min(self._target_m + self.config.approach_step_m, g.travel_max_m))
            self._tick()

    def _back_off(self) -> None:
        """Open by backoff_m and wait for the force to fall, so the squeeze meets the face
        anew; the estimation starts here (the fast close's contact is too coarse for it)."""
        g = self.rig.gripper.geometry
        self._step(max(self._target_m - self.config.backoff_m, g.travel_min_m))
        deadline = self.rig.clock.now() + self.config.open_timeout_s
        while self._latest_force_n >= self.config.pipeline.contact_threshold_n:
            if self.rig.clock.now() >= deadline:
                raise _SafeStop("no_backoff", f"the force stayed at {self._latest_force_n:.2f} "
                                f"N after opening by {self.config.backoff_m * 1000:g} mm")
            self._tick()
        self._estimating = True

    def _squeeze(self) -> tuple[str, str]:
        c = self.config
        ticks_per_step = max(1, round(c.squeeze_step_period_s / c.tick_s))
        force_before = self._latest_force_n
        while True:
            for _ in range(ticks_per_step):
                self._tick()
            compression = self.pipeline.compression_m
            if compression is not None and compression >= c.target_compression_m:
                return "target_compression", f"compression {compression * 1000:.2f} mm"
            force = self._latest_force_n
            # The next step's rise, taken as 1.5x the last (the sponge stiffens as it goes).
            predicted = force + 1.5 * max(force - force_before, 0.0)
            if predicted >= c.force_limit_n:
                return "force_limit", (f"force {force:.2f} N: the next step would reach "
                                       f"{predicted:.2f} N of the {c.force_limit_n:g} N limit")
            if self._target_m + c.squeeze_step_m > self.rig.gripper.geometry.travel_max_m:
                return "travel_end", "the jaws reached their closed stop"
            force_before = force
            self._step(self._target_m + c.squeeze_step_m)

    def _release(self) -> str:
        """Open; if that fails, torque off everything. Returns "" or what went wrong."""
        try:
            self._open()
        except Exception as error:
            # Opening failed: nothing left but to let the servos go limp. The session still
            # ends normally so that what was recorded reaches the summary and the recording.
            self.rig.safe_stop()
            return f"release failed ({type(error).__name__}: {error}): torque off"
        return ""

    # ------------------------------------------------------------------ one tick
    def _step(self, target_m: float) -> None:
        u_m = target_m - self._target_m
        self.rig.gripper.move_to(target_m)
        self._target_m = target_m
        now = self.rig.clock.now()
        self.observers.command(now, "gripper", {"target_m": target_m, "u_m": u_m})
        if self._estimating:
            self.feed.push(COMMAND, now, u_m)

    def _wait(self, seconds: float) -> None:
        end = self.rig.clock.now() + seconds
        while self.rig.clock.now() < end:
            self._tick()

    def _tick(self) -> None:
        """Let one tick pass; drain the force, read the encoder, feed, check safety."""
        if self._stop_request is not None and self._guarded:
            raise _SafeStop(*self._stop_request)
        self.rig.sleep(self.config.tick_s)
        readings = self.rig.force.read()
        if readings:
            self.observers.force(readings)
        for reading in readings:
            if self._estimating:
                self.feed.push(FORCE, reading.t_s, reading.force_n)
            self._max_force_n = max(self._max_force_n, reading.force_n)
        if readings:
            self._last_force_t_s = readings[-1].t_s
            self._latest_force_n = readings[-1].force_n
        state = self.rig.gripper.read()
        now = self.rig.clock.now()
        self.observers.gripper(now, state)
        if self._estimating:
            self.feed.push(ENCODER, now, state.theta_rad)
            self.feed.release(self._last_force_t_s)
        if not self._guarded:
            return
        silent_s = now - self._last_force_t_s
        if silent_s > self.config.watchdog_s:
            raise _SafeStop("watchdog", f"no force sample for {silent_s * 1000:.1f} ms "
                            f"(limit {self.config.watchdog_s * 1000:.0f} ms)")
        peak = max((r.force_n for r in readings), default=0.0)
        if peak >= self.config.force_limit_n:
            # Back off one squeeze step at once, then end the squeeze.
            self._step(max(self._target_m - self.config.squeeze_step_m,
                           self.rig.gripper.geometry.travel_min_m))
            raise _SafeStop("force_limit", f"a reading of {peak:.2f} N reached the "
                            f"{self.config.force_limit_n:g} N limit")
