"""The grasp session's state machine.

    health -> home -> locate (stereo) -> approach (PBVS) -> open -> close (until contact)
      -> squeeze (steps u_t) -> hold -> [force_hold] -> release -> retreat (lift, home)

The first home goes at `first_move_speed_rad_s` (the arm may start anywhere). Before the close,
with the jaws open, the sensor must read ~0 (`safety.zero_check`). The close is fast (coarse
contact); the squeeze opens by `backoff_m` and meets the object again at its own slow pace,
and only from there are the streams fed to the estimation. The hold keeps the motor still
(the object relaxes); with `hold_compression_m` the force hold follows (`holding`: the force
the fitted curve gives for that compression, under the same safety checks), and the
estimation ends before it. After a fault the arm holds where
it is (torque on, again if a power loss left it limp) and only the gripper lets go.

What each tick reads and feeds, and the safety checks that end a grasp, are in
host/docs/session.md, "Every tick, and the safety checks".
"""

from __future__ import annotations

import bisect
import contextlib
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..clock import Clock, Deadline
from ..devices.dynamixel.errors import DynamixelError, PortLostError
from ..estimation.pipeline import StiffnessPipeline
from ..estimation.recording import CAMERA, COMMAND, ENCODER, FORCE
from ..estimation.rls import EstimateNotReadyError
from ..kinematics import UnreachableTargetError, forward
from ..link.records import ForceSample
from ..servoing import PositionBasedServo, ServoingError
from .config import SessionConfig
from .feed import EventFeed
from .holding import ForceHoldController, HoldingResult, HoldTarget, hold_target
from .interfaces import (
    ArmDevice,
    DeviceHealth,
    LocatedTarget,
    LocateError,
    Rig,
    SessionError,
)
from .observer import SessionObserver, SessionObservers
from .safety import ForceSafety, LoadCrossCheck, servo_jaw_force_n, zero_check

PHASES = ("health", "home", "locate", "approach", "open", "close", "squeeze", "hold",
          "release", "retreat")
# Between the hold and the release, only with `SessionConfig.hold_compression_m` (`holding`).
FORCE_HOLD = "force_hold"
# Failures after which the arm stays where it is: a bus that cannot be trusted (and after
# any requested stop: whoever asked wants the rig still). After them every servo is first
# made to hold where it is (a power loss leaves them limp) before the gripper opens.
NO_RETREAT = ("dynamixel_failure", "device_error")
# The grasp: the watchdog, the force limit and the front camera's watch are armed.
GRASP_PHASES = ("close", "squeeze", "hold", FORCE_HOLD)
# A requested stop ends the session (from the release on it is ignored).
STOPPABLE_PHASES = ("home", "locate", "approach", "open", *GRASP_PHASES)
ENCODER_HISTORY = 64  # encoder readings kept for frames to join: far more than a latency
# While the servos do not answer after a bus failure, they are asked again this often (s):
# a power loss keeps them silent for a while, and each try costs a transaction's retries.
RECOVER_RETRY_S = 0.1
# A frame may wait this much beyond its camera's latency to reach the session (transport and
# decoding jitter); later ones are counted late and not fused.
CAMERA_ARRIVAL_MARGIN_S = 0.02


class _SafeStop(Exception):
    """Raised inside a phase to end the session's motion now; the reason goes to the
    summary."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


@dataclass
class SessionResult:
    """What a session did: stop_reason and its detail, the time of each phase (s), the
    health report, the largest force read (N), the pipeline, the event feed (its updates and
    recording), the force limit (N) and how far from the target the approach ended (m);
    target_m: the goal the approach went to (m, base frame), located: the stereo locator's
    result (None when the rig has no stereo pair), grasp_point_m: where the approach put
    the grasp point (m, base frame, from the arm's encoders), camera_stats: each camera's
    counters; last_force_t_s: the newest force sample's time, and release_command_t_s: when
    the release told the gripper to open (s, the rig's clock; after a watchdog stop their
    difference is how long the jaws went on squeezing a silent sensor)."""

    stop_reason: str
    detail: str
    phase_durations_s: dict[str, float]
    health: list[DeviceHealth]
    max_force_n: float
    pipeline: StiffnessPipeline
    feed: EventFeed
    force_limit_n: float
    approach_error_m: float | None
    target_m: np.ndarray | None = None
    located: LocatedTarget | None = None
    grasp_point_m: np.ndarray | None = None
    camera_stats: dict[str, Any] | None = None
    last_force_t_s: float | None = None
    release_command_t_s: float | None = None
    holding: HoldingResult | None = None  # the force hold's (None: none was asked for)


class _ObservedArm:
    """The rig's arm, each joint reading also given to the observers (the log's /arm): the
    arm's path through home, approach and retreat is part of the record."""

    def __init__(self, arm: ArmDevice, clock: Clock, observers: SessionObservers) -> None:
        self._arm, self._clock, self._observers = arm, clock, observers

    def read_joint_angles(self) -> np.ndarray:
        """The joint angles (rad, JOINT_NAMES order)."""
        theta = self._arm.read_joint_angles()
        self._observers.arm(self._clock.now(), theta)
        return theta

    def command_joint_angles(self, theta: np.ndarray) -> None:
        """Command the joints (rad, JOINT_NAMES order)."""
        self._arm.command_joint_angles(theta)


class GraspSession:
    """One grasp on `rig`. `on_phase(name)` is called as each phase begins."""

    def __init__(self, rig: Rig, config: SessionConfig | None = None,
                 on_phase: Callable[[str], object] | None = None,
                 observers: list[SessionObserver] | None = None, *,
                 squeeze_done: Callable[[], tuple[str, str] | None] | None = None) -> None:
        self.rig = rig
        # Asked after each squeeze step: a (stop reason, detail) ends the squeeze there, as
        # the target compression does (the on-line inspection's certain verdict).
        self._squeeze_done = squeeze_done
        self.config = config or SessionConfig()
        self.safety = ForceSafety.of(self.config)
        self.load_check = LoadCrossCheck.of(self.config)
        self.on_phase = on_phase or (lambda _name: None)
        self.observers = SessionObservers(observers)
        self.arm = _ObservedArm(rig.arm, rig.clock, self.observers)
        self.pipeline = StiffnessPipeline(self.config.pipeline)
        self.feed = EventFeed(self.pipeline,
                              lambda update: self.observers.update(update, self.pipeline),
                              self.observers.fed)
        self._stop_request: tuple[str, str] | None = None
        self._next_tick_s: float | None = None  # when the next tick is due (rig clock, s)
        self._durations: dict[str, float] = {}
        self._phase: str | None = None
        self._phase_start_s = 0.0
        self._target_m = 0.0
        self._last_force_t_s = -math.inf
        self._latest_force_n = 0.0
        self._tick_force_n: float | None = None  # the last tick's mean force (None: no sample)
        self._deepest_target_m = -math.inf  # the squeeze's deepest jaw target (m)
        self._gripper_x_m = math.nan  # the jaw travel the last tick read (m, encoder)
        self.holding: HoldingResult | None = None
        self._max_force_n = 0.0
        self._zero_forces_n: list[float] | None = None  # collected while the zero is checked
        self._estimating = False  # streams go to the pipeline (and the recording)
        self._last_frame_t_s = -math.inf
        # The encoder readings fed lately (their times), which camera frames join.
        self._encoder_times_s: deque[float] = deque(maxlen=ENCODER_HISTORY)
        self._first_encoder_t_s = math.inf
        self._frames_late = 0  # frames that came after the feed had passed their time
        self._release_command_t_s: float | None = None  # when the release told it to open
        self._force_stale = False  # no force sample for over watchdog_s: hold still
        self._hold_s = 0.0  # the feed releases events this long after the newest force
        self.approach_error_m: float | None = None
        self.target_m: np.ndarray | None = None
        self.located: LocatedTarget | None = None
        self.grasp_point_m: np.ndarray | None = None

    # ------------------------------------------------------------------ the run
    def request_stop(self, reason: str = "interrupted", detail: str = "stop requested") -> None:
        """Ask the session to stop safely at its next tick or arm step, in any phase (safe
        from a signal handler or another thread): the home or approach ends with the arm held
        where it is, or the grasp ends; the gripper opens, there is no retreat, and `run`
        returns normally with this reason (the log closes normally). Ignored once the release
        has begun."""
        self._stop_request = (reason, detail)

    def run(self) -> SessionResult:
        health = self._health()
        reason, detail = "released", ""
        try:
            self._enter("home")
            self._home(self._first_move_speed_rad_s())
            self._enter("locate")
            goal = self._locate()
            self._enter("approach")
            self._approach(goal)
            self._enter("open")
            self.rig.gripper.set_torque_limit(self.config.torque_limit)
            self._open()
            self._check_zero()
            self._enter("close")
            self._start_camera()
            self._close_to_contact()
            self._enter("squeeze")
            self._back_off()
            reason, detail = self._squeeze()
            self._enter("hold")
            self._tick_until(lambda: False, self.config.hold_s)
            if self.config.hold_compression_m is not None:
                self._force_hold(self.config.hold_compression_m)
        except _SafeStop as stop:
            reason, detail = stop.reason, str(stop)
        except DynamixelError as error:
            reason, detail = "dynamixel_failure", f"{type(error).__name__}: {error}"
        except SessionError:
            raise
        except Exception as error:  # any device failure mid-grasp ends in a safe stop
            if not self._grasping:
                raise
            reason, detail = "device_error", f"{type(error).__name__}: {error}"
        self._estimating = False
        if self.config.hold_compression_m is not None and self.holding is None:
            self.holding = HoldingResult(HoldTarget(
                self.config.hold_compression_m, None,
                f"the grasp ended ({reason}) before the force hold"))
        bus_failed = reason in NO_RETREAT
        if bus_failed:
            self._hold_still()
        elif not self._grasping:
            self._hold_arm()
        # The estimation ends with the grasp: the release (the jaw leaving the sponge, force 0
        # at negative compression) is not the object's law and would bend the fit.
        self.feed.finish()
        self._enter("release")
        failure = self._release(bus_failed)
        if not failure and reason not in NO_RETREAT and self._stop_request is None:
            self._enter("retreat")
            failure = self._retreat()
        if failure:
            detail = f"{detail}; {failure}" if detail else failure
        self._enter(None)
        self.observers.stop(self.rig.clock.now(), reason, detail)
        return SessionResult(reason, detail, dict(self._durations), health, self._max_force_n,
                             self.pipeline, self.feed, self.config.force_limit_n,
                             self.approach_error_m, self.target_m, self.located,
                             self.grasp_point_m, self._camera_stats(),
                             self._last_force_t_s if math.isfinite(self._last_force_t_s)
                             else None, self._release_command_t_s, self.holding)

    def _camera_stats(self) -> dict[str, Any]:
        cameras: dict[str, Any] = {}
        if self.rig.camera is not None:
            cameras["front"] = {**self.rig.camera.stats(), "frames_late": self._frames_late}
        if self.rig.locator is not None:
            for camera in self.rig.locator.cameras:
                cameras[camera.name] = camera.stats()
        return cameras

    @property
    def _grasping(self) -> bool:
        """From the close to the end of the hold: the safety checks and the camera's watch
        are armed, and a device failure ends the grasp instead of the session."""
        return self._phase in GRASP_PHASES

    def _check_stop(self) -> None:
        if self._stop_request is not None and self._phase in STOPPABLE_PHASES:
            raise _SafeStop(*self._stop_request)

    def _sleep(self, seconds: float) -> None:
        """The rig's sleep, for the home and the approach: a requested stop ends them."""
        self._check_stop()
        self.rig.sleep(seconds)

    def _hold_arm(self) -> None:
        """Stopped before the grasp: keep the arm where it is (the approach's last goal may
        be ahead of it). Best effort: the bus may be what failed."""
        # Nothing more to do if this fails too: the release's safe stop holds it if it can.
        with contextlib.suppress(Exception):
            self.arm.command_joint_angles(self.arm.read_joint_angles())

    def _hold_still(self) -> bool:
        """Every servo holds where it is, torque on (`Rig.hold_still`), and the gripper's
        torque cap is set again (a power loss resets it to full); whether that worked."""
        try:
            self.rig.hold_still()
            self.rig.gripper.set_torque_limit(self.config.torque_limit)
        except Exception:  # the bus may still be out: the caller says what to do next
            return False
        return True

    def _recover(self) -> bool:
        """`_hold_still` again and again for up to recover_timeout_s (s) of the rig's clock:
        servos whose power is out do not answer, and come back limp. Whether it worked."""
        deadline = Deadline(self.rig.clock, self.config.recover_timeout_s)
        while not self._hold_still():
            if deadline.expired():
                return False
            self.rig.sleep(RECOVER_RETRY_S)
        return True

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
        """Every device's own report, then the streams: force samples and front camera
        frames must actually arrive within 2 x watchdog_s."""
        self._enter("health")
        report = list(self.rig.health())
        camera = self.rig.camera
        camera_error = ""
        self.rig.force.read()  # drop what queued before the session
        try:
            if camera is not None:
                camera.read()
        except Exception as error:
            camera_error = f"{type(error).__name__}: {error}"
        window_s = 2 * self.config.watchdog_s
        self.rig.sleep(window_s)
        samples = self.rig.force.read()
        report.append(DeviceHealth("force stream", bool(samples),
                                   f"{len(samples)} samples in {window_s:g} s"))
        if camera is not None:
            frames = []
            if not camera_error:
                try:
                    frames = camera.read()
                except Exception as error:
                    camera_error = f"{type(error).__name__}: {error}"
            seen = sum(frame.p_px is not None for frame in frames)
            report.append(DeviceHealth(
                "front camera stream", bool(frames) and not camera_error,
                camera_error or f"{len(frames)} frames in {window_s:g} s, marker in {seen}"))
        missing = [item for item in report if not item.ok]
        if missing:
            lines = "; ".join(f"{item.name}: {item.detail}" for item in missing)
            raise SessionError(f"health check failed ({len(missing)} of {len(report)} "
                               f"devices): {lines}")
        return report

    def _first_move_speed_rad_s(self) -> float | None:
        """The first home's speed cap (rad/s): the first move's, or a home's if slower."""
        caps = [cap for cap in (self.config.first_move_speed_rad_s,
                                self.config.home_speed_rad_s) if cap is not None]
        return min(caps, default=None)

    def _home(self, speed_rad_s: float | None) -> None:
        """The arm to home_joint_rad, every joint's speed capped at speed_rad_s (rad/s; None:
        the configured speeds), which come back once it is there."""
        home = np.asarray(self.config.home_joint_rad, dtype=float)
        timeout_s = self.config.home_timeout_s
        if speed_rad_s is not None:
            self.rig.set_arm_speed(speed_rad_s)
            distance_rad = float(np.max(np.abs(self.arm.read_joint_angles() - home)))
            timeout_s += distance_rad / speed_rad_s
        try:
            self._reach(home, timeout_s)
        except BaseException:
            if speed_rad_s is not None:
                self._hold_arm()  # stopped where it is before its speed goes back up
                with contextlib.suppress(Exception):  # the bus may be what failed
                    self.rig.set_arm_speed(None)
            raise
        if speed_rad_s is not None:
            self.rig.set_arm_speed(None)

    def _reach(self, home: np.ndarray, timeout_s: float) -> None:
        """Command home (rad) and wait until the arm is within home_tolerance_rad of it."""
        arm = self.arm
        arm.command_joint_angles(home)
        deadline = Deadline(self.rig.clock, timeout_s)
        while True:
            error = float(np.max(np.abs(arm.read_joint_angles() - home)))
            if error <= self.config.home_tolerance_rad:
                return
            if deadline.expired():
                raise SessionError(f"the arm did not reach home in {timeout_s:g} s (off by "
                                   f"{math.degrees(error):.1f} deg)")
            self._sleep(self.config.tick_s)

    def _locate(self) -> np.ndarray:
        """The target in the base frame: the rig's stereo locator, or the rig's own answer
        when it has no stereo pair."""
        locator = self.rig.locator
        if locator is None:
            goal = np.asarray(self.rig.locate_target(), dtype=float)
            self.observers.target(self.rig.clock.now(), goal, {"source": "rig"})
        else:
            try:
                located = locator.locate()
            except LocateError as error:
                raise SessionError(f"locate failed: {error}") from None
            for frame in located.frames:
                self.observers.detection(frame.t_s, frame.camera, frame.uv_px, frame.image)
            goal = np.asarray(located.position_m, dtype=float)
            self.located = located
            self.observers.target(self.rig.clock.now(), goal,
                                  {"source": "stereo", **located.to_json()})
        self.target_m = goal
        return goal

    def _servo_to(self, goal_m: np.ndarray) -> tuple[bool, float, int]:
        """PBVS (eq. 1) of the grasp point to goal_m (m, base frame): converged, the final
        error (m) and the steps taken; ServoingError if it diverged."""
        servo = PositionBasedServo(self.arm, self.rig.arm_geometry, self.config.pbvs,
                                   self.rig.clock, self._sleep)
        outcome = servo.run(goal_m)
        return outcome.converged, outcome.final_error_m, outcome.iterations

    def _approach(self, goal_m: np.ndarray) -> None:
        try:
            converged, error_m, steps = self._servo_to(goal_m)
        except UnreachableTargetError as error:
            x, y, z = goal_m * 1000
            raise SessionError(f"the target at ({x:.0f}, {y:.0f}, {z:.0f}) mm cannot be "
                               f"reached: {error}; move the object closer to the arm") from None
        except ServoingError as error:
            raise SessionError(f"the approach failed: {error}") from None
        if not converged:
            raise SessionError(f"the approach did not converge in {steps} steps "
                               f"({error_m * 1000:.1f} mm short of the target)")
        self.approach_error_m = error_m
        self.grasp_point_m = forward(self.arm.read_joint_angles(), self.rig.arm_geometry)

    def _retreat(self) -> str:
        """Lift the grasp point by retreat_lift_m, then home. Returns "" or what went wrong
        (the grasp is over: a retreat that fails is reported, not raised)."""
        try:
            if self.config.retreat_lift_m > 0:
                here = forward(self.arm.read_joint_angles(), self.rig.arm_geometry)
                lifted = here + np.array([0.0, 0.0, self.config.retreat_lift_m])
                converged, error_m, _ = self._servo_to(lifted)
                if not converged:
                    return (f"retreat: the lift stopped {error_m * 1000:.1f} mm short; the arm "
                            "stays there")
            self._home(self.config.home_speed_rad_s)
        except (SessionError, ServoingError, UnreachableTargetError, DynamixelError) as error:
            return f"retreat failed ({type(error).__name__}: {error}); the arm stays there"
        return ""

    def _open(self) -> None:
        """Open fully and wait for it; raise SessionError if it does not get there."""
        g = self.rig.gripper.geometry
        self.rig.gripper.move_to(g.travel_min_m)
        now = self.rig.clock.now()
        self.observers.command(now, "gripper", {"target_m": g.travel_min_m,
                                                "u_m": g.travel_min_m - self._target_m})
        if self._phase == "release" and self._release_command_t_s is None:
            self._release_command_t_s = now
        self._target_m = g.travel_min_m

        def opened() -> bool:
            state = self.rig.gripper.read()
            done = (not state.servo.moving
                    and state.x_m <= g.travel_min_m + self.config.approach_step_m)
            if done:
                # Recorded: the ticks record the state before this read, and at full speed
                # the jaw travels millimetres in a tick, so the record would end half open.
                self.observers.gripper(self.rig.clock.now(), state)
            return done

        if not self._tick_until(opened, self.config.open_timeout_s):
            raise SessionError(f"the gripper did not open in {self.config.open_timeout_s:g} s")

    def _check_zero(self) -> None:
        """With the jaws open and still, before the close: the sensor's mean over
        zero_window_s must be within zero_tolerance_n of zero (`safety.zero_check`)."""
        self._zero_forces_n = []
        try:
            self._tick_until(lambda: False, self.config.zero_window_s)
            forces_n = self._zero_forces_n
        finally:
            self._zero_forces_n = None
        why = zero_check(forces_n, self.config.zero_tolerance_n)
        if why is not None:
            raise _SafeStop("sensor_not_zero", why)

    def _close_to_contact(self) -> None:
        g = self.rig.gripper.geometry
        while self._latest_force_n < self.config.contact_force_n:
            if self._target_m >= g.travel_max_m:
                raise _SafeStop("no_contact", "the jaws closed fully without touching anything")
            if not self._force_stale:  # no closing without fresh force readings
                self._step(min(self._target_m + self.config.approach_step_m, g.travel_max_m))
            self._tick()

    def _back_off(self) -> None:
        """Open by backoff_m and wait for the force to fall, so the squeeze meets the face
        anew; the estimation starts here (the fast close's contact is too coarse for it)."""
        g = self.rig.gripper.geometry
        self._step(max(self._target_m - self.config.backoff_m, g.travel_min_m))

        def off() -> bool:
            return self._latest_force_n < self.config.pipeline.contact_threshold_n

        if not (off() or self._tick_until(off, self.config.open_timeout_s)):
            raise _SafeStop("no_backoff", f"the force stayed at {self._latest_force_n:.2f} "
                            f"N after opening by {self.config.backoff_m * 1000:g} mm")
        self._estimating = True

    def _squeeze(self) -> tuple[str, str]:
        c = self.config
        ticks_per_step = max(1, round(c.squeeze_step_period_s / c.tick_s))
        force_before = self._latest_force_n
        while True:
            for _ in range(ticks_per_step):
                self._tick()
            decided = None if self._squeeze_done is None else self._squeeze_done()
            if decided is not None:
                return decided
            compression = self.pipeline.compression_m
            if compression is not None and compression >= c.target_compression_m:
                return "target_compression", f"compression {compression * 1000:.2f} mm"
            force = self._latest_force_n
            too_far = self.safety.next_step_too_far(force, force_before)
            if too_far is not None:
                return "force_limit", too_far
            if self._target_m + c.squeeze_step_m > self.rig.gripper.geometry.travel_max_m:
                return "travel_end", "the jaws reached their closed stop"
            if self._force_stale:
                continue  # no squeezing without fresh force readings: hold, and tick on
            force_before = force
            self._step(self._target_m + c.squeeze_step_m)
            self._deepest_target_m = max(self._deepest_target_m, self._target_m)

    def _force_hold(self, requested_m: float) -> None:
        """Hold at the fitted curve's force for requested_m (m) for force_hold_s (`holding`);
        the estimation ends first (a force held while the compression moves back is not the
        loading curve). Skipped, with the reason in `holding`, when the target is refused."""
        c = self.config
        self.feed.finish()
        self._estimating = False
        fitted = [u.compression_m for u in self.feed.updates if u.fitted]
        try:
            curve = self.pipeline.curve()
        except EstimateNotReadyError:
            curve = None
        target = hold_target(curve, requested_m, max(fitted, default=None), c.force_limit_n,
                             c.contact_force_n)
        self.holding = HoldingResult(target, self.rig.clock.now(), c.force_hold_settle_s)
        if target.force_n is None:
            return
        self._enter(FORCE_HOLD)
        self.holding.start_s = self.rig.clock.now()
        g = self.rig.gripper.geometry
        controller = ForceHoldController(target.force_n, c.force_hold_gain_m_per_n,
                                         c.force_hold_step_m, g.travel_min_m,
                                         min(max(self._deepest_target_m, self._target_m),
                                             g.travel_max_m))
        # The compression estimate goes on from the estimation's last one: the jaw moves as
        # the motor (encoder) does, less the gripper's bend F / k_g.
        k_g = c.pipeline.estimation.gripper.k_g_n_per_m
        state = self.rig.gripper.read()
        jaw_zero_m = (state.x_m - self._latest_force_n / k_g
                      - (self.pipeline.compression_m or 0.0))
        deadline = Deadline(self.rig.clock, c.force_hold_s)
        while not deadline.expired():
            self._tick()
            force_n = self._tick_force_n
            if force_n is None or self._force_stale:
                continue  # no move without fresh force readings
            now = self.rig.clock.now()
            compression_m = self._gripper_x_m - force_n / k_g - jaw_zero_m
            self.holding.ticks.append((now, force_n, compression_m, self._target_m))
            self.observers.holding(now, {"target_force_n": target.force_n, "force_n": force_n,
                                         "compression_m": compression_m,
                                         "target_m": self._target_m})
            next_m = controller.next_target_m(self._target_m, force_n)
            if next_m != self._target_m:
                self._step(next_m)

    def _release(self, bus_failed: bool) -> str:
        """Open the gripper; the arm is never let go. After a bus failure every servo is
        first made to hold where it is (`_hold_still`: a power loss leaves them limp, and a
        limp arm falls). If opening fails, the servos get recover_timeout_s to answer
        again (a power loss) and the gripper is opened again; failing that, the rig's safe
        stop (the arm holds, the gripper is told to open or goes limp). The session still
        ends normally, so that what was recorded reaches the summary and the recording.
        Returns "" or what went wrong."""
        if bus_failed:
            self._hold_still()
        try:
            self._open()
            return ""
        except PortLostError:
            # Nothing reaches the servos any more, not even a torque off: they hold their
            # last goal until their power goes. Say so plainly.
            return ("release impossible, the bus's port is gone: the servos hold their last "
                    "goal; switch their power off")
        except Exception as error:
            failure = f"{type(error).__name__}: {error}"
        if self._recover():
            try:
                self._open()
                return (f"the release failed at first ({failure.partition(':')[0]}); once the "
                        "servos answered again they held where they were and the gripper "
                        "opened")
            except Exception as error:
                failure = f"{failure}; again: {type(error).__name__}: {error}"
        return f"release failed ({failure}): {self.rig.safe_stop()}"

    # ------------------------------------------------------------------ one tick
    def _step(self, target_m: float) -> None:
        u_m = target_m - self._target_m
        self.rig.gripper.move_to(target_m)
        self._target_m = target_m
        now = self.rig.clock.now()
        self.observers.command(now, "gripper", {"target_m": target_m, "u_m": u_m})
        if self._estimating:
            self.feed.push(COMMAND, now, u_m)

    def _tick_until(self, done: Callable[[], bool], seconds: float) -> bool:
        """Tick until done() (asked after each tick) or for `seconds` (s); whether done."""
        deadline = Deadline(self.rig.clock, seconds)
        while not deadline.expired():
            self._tick()
            if done():
                return True
        return False

    def _start_camera(self) -> None:
        """Watch the front camera from now on (its backlog from before is dropped)."""
        camera = self.rig.camera
        if camera is None:
            return
        if self.config.fuse_camera:
            # A frame arrives up to its latency after it was taken, then waits for the tick.
            self._hold_s = camera.latency_s + self.config.tick_s + CAMERA_ARRIVAL_MARGIN_S
        self._last_frame_t_s = self.rig.clock.now()
        self._read_camera()

    def _read_camera(self) -> None:
        """The front camera's new frames: reported, fed while estimating, and watched.

        A frame is fed at the time of the encoder reading taken nearest its capture (within
        half a tick), so the two are fused in one EKF update. Fed at its own time, a frame
        would open an update of its own: a prediction (more process noise) with the camera's
        weak correction (its sigma is 40x the encoder's), scored between encoder readings:
        on seeds 0-3 the compression RMSE was 39-53 um that way against 32-42 um this way.
        The jaw moves at most ~10 um in half a tick, 1/100 of the camera's noise. A frame
        whose capture time is a guess (`CameraFrame.timed` False) is shown, not fused.
        """
        try:
            frames = self.rig.camera.read()
        except Exception as error:
            raise _SafeStop("camera_failure", f"the front camera failed "
                            f"({type(error).__name__}: {error})") from None
        for frame in frames:
            self.observers.detection(frame.t_s, frame.camera, frame.uv_px, frame.image)
            if (self._estimating and self.config.fuse_camera and frame.timed
                    and self._encoder_times_s
                    and frame.t_s >= self._first_encoder_t_s - self.config.tick_s / 2):
                t_s = self._encoder_time_near(frame.t_s)
                if t_s > self.feed.released_up_to_s:
                    self.feed.push(CAMERA, t_s, frame.p_px)
                else:
                    self._frames_late += 1
            self._last_frame_t_s = max(self._last_frame_t_s, frame.t_s)
        silent_s = self.rig.clock.now() - self._last_frame_t_s
        if silent_s > self.config.camera_timeout_s:
            raise _SafeStop("camera_failure", f"no front camera frame for {silent_s:.2f} s "
                            f"(limit {self.config.camera_timeout_s:g} s)")

    def _sleep_to_next_tick(self) -> None:
        """Sleep until the next tick is due: ticks keep their period on the wall clock however
        long a tick's reads took (a fixed sleep after them stretched 10 ms ticks to 11-13 ms,
        and every squeeze step with them). More than a tick behind (after a phase that does
        not tick, or a stall), the schedule restarts from now instead of rushing to catch up."""
        tick_s = self.config.tick_s
        now = self.rig.clock.now()
        due = self._next_tick_s
        if due is None or now > due + tick_s:
            due = now + tick_s
        self.rig.sleep(max(0.0, due - now))
        self._next_tick_s = due + tick_s

    def _encoder_time_near(self, t_s: float) -> float:
        """The time of the encoder reading fed nearest t_s (s), if within half a tick; else
        t_s itself."""
        times = self._encoder_times_s
        k = bisect.bisect_left(times, t_s)
        nearby = [times[i] for i in (k - 1, k) if 0 <= i < len(times)]
        nearest = min(nearby, key=lambda e: abs(e - t_s), default=None)
        if nearest is not None and abs(nearest - t_s) <= self.config.tick_s / 2:
            return nearest
        return t_s

    def _take_force(self, readings: list[ForceSample]) -> float:
        """Report and feed force readings; their peak (N, 0 without readings)."""
        if not readings:
            return 0.0
        self.observers.force(readings)
        if self._estimating:
            for reading in readings:
                self.feed.push(FORCE, reading.t_host_s, reading.force_n)
        if self._zero_forces_n is not None:
            self._zero_forces_n.extend(reading.force_n for reading in readings)
        peak = max(reading.force_n for reading in readings)
        self._tick_force_n = sum(reading.force_n for reading in readings) / len(readings)
        self._max_force_n = max(self._max_force_n, peak)
        self._last_force_t_s = readings[-1].t_host_s
        self._latest_force_n = readings[-1].force_n
        return peak

    def _force_silence(self) -> tuple[float, float]:
        """How long the board has sent no sample (s), judged after draining its port: a
        sample's time is when the board took it, so what a stall of this process left unread
        in the port still counts as heard. And the peak (N) of what the drain brought."""
        silent_s = self.rig.clock.now() - self._last_force_t_s
        if not self.safety.stale(silent_s):
            return silent_s, 0.0
        self.rig.force.sync()
        peak = self._take_force(self.rig.force.read())
        return self.rig.clock.now() - self._last_force_t_s, peak

    def _tick(self) -> None:
        """Let one tick pass; drain the force, read the encoder and the front camera, feed,
        check safety."""
        self._check_stop()
        self._sleep_to_next_tick()
        self._tick_force_n = None
        peak = self._take_force(self.rig.force.read())
        state = self.rig.gripper.read()
        self._gripper_x_m = state.x_m
        now = self.rig.clock.now()
        self.observers.gripper(now, state)
        if self._estimating:
            self.feed.push(ENCODER, now, state.theta_rad)
            if not self._encoder_times_s:
                self._first_encoder_t_s = now  # frames taken before it are not estimated
            self._encoder_times_s.append(now)
        grasping = self._grasping
        if grasping and self.rig.camera is not None:
            self._read_camera()
        if not grasping:
            if self._estimating:
                self.feed.release(min(self._last_force_t_s, now - self._hold_s))
            return
        silent_s, late_peak = self._force_silence()
        peak = max(peak, late_peak)
        if self._estimating:
            self.feed.release(min(self._last_force_t_s, now - self._hold_s))
        self._force_stale = self.safety.stale(silent_s)
        if self._force_stale:
            stop = self.safety.watchdog_stop(silent_s, self.rig.force.connected())
            if stop is not None:
                raise _SafeStop("watchdog", stop)
        stop = self.safety.limit_reached(peak)
        if stop is not None:
            # Back off one squeeze step at once, then end the squeeze.
            self._step(max(self._target_m - self.config.squeeze_step_m,
                           self.rig.gripper.geometry.travel_min_m))
            raise _SafeStop("force_limit", stop)
        if not self._force_stale:
            servo_n = servo_jaw_force_n(state.servo.torque_nm, state.theta_rad,
                                        self.rig.gripper.geometry)
            stop = self.load_check.judge(self._target_m, self._latest_force_n, servo_n)
            if stop is not None:
                raise _SafeStop("force_mismatch", stop)
