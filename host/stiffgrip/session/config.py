"""The grasp session's settings: SI units (m, N, s, rad), with the paper's sponge in mind."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ..estimation.change import ChangeDetectorConfig
from ..estimation.config import EstimationConfig
from ..estimation.pipeline import PipelineConfig
from ..servoing import PbvsConfig

SESSION_DETECTOR_REFERENCE_S = 2.0


def session_pipeline_config(estimation: EstimationConfig | None = None) -> PipelineConfig:
    """The estimation the session runs: the default, compensating the gripper's compliance
    (the encoder sees the motor side, F/k_g beyond the jaw, and the grasp force is known).

    The change detector learns its reference over the first 2 s of contact, not the default
    4 s: a session's squeeze lasts about 4.5 s, and with 4 s of learning it would have
    watched for damage only in the last half second. estimation: the rig's own (a rig
    config's `[estimation] file`); the defaults otherwise."""
    base = estimation or EstimationConfig.default()
    estimation = dataclasses.replace(
        base, filter=dataclasses.replace(base.filter, compensate_compliance=True))
    return PipelineConfig(estimation=estimation,
                          detector=ChangeDetectorConfig(
                              reference_s=SESSION_DETECTOR_REFERENCE_S))


@dataclass(frozen=True)
class SessionConfig:
    """What the session does and where it stops.

    tick_s: the control period (encoder read, force drain, safety checks), s.
    home_joint_rad: the arm's home pose (JOINT_NAMES order), rad; home_tolerance_rad and
        home_timeout_s: when it counts as reached, and how long it may take (a speed-capped
        home gets the time its cap needs on top).
    home_speed_rad_s: every arm joint's speed cap while homing, rad/s (None: the servos' own
        configured speeds).
    first_move_speed_rad_s: the cap for the first move after start (the first home), rad/s,
        on every arm joint; the configured speeds come back after it. None: no slower than a
        later home. A rig config's `[session]` gives 5 rpm unless it says otherwise: the arm
        may start anywhere, and its first move should give a person time to see it coming.
    open_timeout_s: how long opening (and releasing) may take, s.
    approach_step_m: the closing step per tick before contact, m.
    contact_force_n: contact when a force reading reaches this, N.
    zero_tolerance_n, zero_window_s: before the close, with the jaws open and nothing
        between them, the mean force over zero_window_s (s) must be within zero_tolerance_n
        (N) of zero, or the session stops (`sensor_not_zero`): a drifted sensor would read
        as contact at once. Below contact_force_n, for that reason.
    load_check_force_n, load_check_ratio, load_check_travel_m: the gripper servo's load
        against the force sensor, from the close to the end of the hold: once either of the
        two says the jaws push with load_check_force_n (N) or more, the other must say at
        least load_check_ratio of it; a disagreement that lasts while the jaw is commanded
        load_check_travel_m (m) further (either way) stops the grasp (`force_mismatch`).
        The servo's load is turned into a jaw force through eq. 3's lever. (At or above
        force_limit_n the check never judges.)
    backoff_m: after the fast close finds contact, open by this much (m) and let the squeeze
        steps meet the object again: at the squeeze's 10x lower speed the pipeline's contact
        point (and so every compression) lags the true face by 10x less.
    squeeze_step_m, squeeze_step_period_s: the squeeze steps u_t (m) and their period (s).
    target_compression_m: stop squeezing at this compression (the pipeline's estimate), m.
    force_limit_n: the hard force limit, N: the squeeze stops before a step would pass it and
        backs off if a reading reaches it.
    torque_limit: the gripper's torque cap, a fraction of stall torque.
    recover_timeout_s: after a bus failure, how long the release keeps trying to make the
        servos hold where they are (servos whose power came back are limp) and open the
        gripper, s.
    watchdog_s: no force sample for longer than this while the jaws are closed, and the
        board's port gone (unplugged): safe stop, s. With the port still there the jaws hold
        still from then on, and the stop comes watchdog_grace_s later (s): on a busy machine
        the kernel can deliver a live board's bytes tens of milliseconds late.
    camera_timeout_s: no front camera frame for longer than this from the close to the end
        of the hold: the camera has failed, safe stop, s (a frame without the marker is a
        frame: losing the marker is not a failure, the EKF carries on with the encoder).
    hold_s: how long to hold at the end of the squeeze, s: the motor holds still (a position
        hold), and the inspection measures the object's relaxation over it.
    hold_compression_m: after that, hold the object at the force the fitted curve gives for
        this compression (m), for force_hold_s (s): the force hold (`holding`). None: no
        force hold. It must lie within the squeeze (up to target_compression_m).
    force_hold_gain_m_per_n: the force hold's integral gain: each tick the jaw's target moves
        by this much (m) per newton of force error (the tick's mean force against the
        target), closing when the force is short; force_hold_step_m: at most this much (m)
        per tick. The loop gain per tick is the gain times the grip's stiffness seen at the
        motor (object and gripper in series, about 2500 N/m for the sponge at 4 mm): 0.25.
    force_hold_settle_s: the held force and compression are the means over the force hold
        after this (s) from its start (the step from the squeeze's force has settled).
    fuse_camera: feed the front camera's frames to the EKF (False: the camera is still read,
        reported and watched, and the EKF runs on the encoder alone).
    retreat_lift_m: after the release, lift the grasp point by this much (m, base z) before
        going home.
    pbvs: the approach's position-based visual servo (eq. 1).
    pipeline: the on-line estimation.
    """

    tick_s: float = 0.01
    home_joint_rad: tuple[float, float, float, float] = (0.0, 0.2, 1.2, 0.17)
    home_tolerance_rad: float = 0.02
    home_timeout_s: float = 3.0
    home_speed_rad_s: float | None = None
    first_move_speed_rad_s: float | None = None
    open_timeout_s: float = 2.0
    approach_step_m: float = 0.2e-3
    contact_force_n: float = 0.3
    zero_tolerance_n: float = 0.2
    zero_window_s: float = 0.1
    load_check_force_n: float = 3.0
    load_check_ratio: float = 0.25
    load_check_travel_m: float = 1e-3
    backoff_m: float = 1e-3
    squeeze_step_m: float = 0.1e-3
    squeeze_step_period_s: float = 0.05
    target_compression_m: float = 5e-3
    force_limit_n: float = 15.0
    torque_limit: float = 0.5
    recover_timeout_s: float = 2.0
    watchdog_s: float = 0.05
    watchdog_grace_s: float = 0.25
    camera_timeout_s: float = 0.5
    hold_s: float = 0.5
    hold_compression_m: float | None = None
    force_hold_s: float = 2.0
    force_hold_gain_m_per_n: float = 1e-4
    force_hold_step_m: float = 0.05e-3
    force_hold_settle_s: float = 1.0
    fuse_camera: bool = True
    retreat_lift_m: float = 0.05
    pbvs: PbvsConfig = field(default_factory=PbvsConfig)
    pipeline: PipelineConfig = field(default_factory=session_pipeline_config)

    def __post_init__(self) -> None:
        for name in ("tick_s", "home_tolerance_rad", "home_timeout_s", "open_timeout_s",
                     "approach_step_m", "contact_force_n", "backoff_m", "squeeze_step_m",
                     "squeeze_step_period_s", "target_compression_m", "force_limit_n",
                     "torque_limit", "watchdog_s", "camera_timeout_s", "zero_tolerance_n",
                     "zero_window_s", "load_check_force_n", "load_check_ratio",
                     "load_check_travel_m", "recover_timeout_s", "force_hold_s",
                     "force_hold_gain_m_per_n", "force_hold_step_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SessionConfig.{name} must be positive, got {value}")
        for name in ("home_speed_rad_s", "first_move_speed_rad_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"SessionConfig.{name} must be positive or None, got {value}")
        for name in ("hold_s", "retreat_lift_m", "watchdog_grace_s", "force_hold_settle_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SessionConfig.{name} must be zero or positive, got {value}")
        if self.hold_compression_m is not None and not (
                math.isfinite(self.hold_compression_m)
                and 0 < self.hold_compression_m <= self.target_compression_m):
            raise ValueError(f"SessionConfig.hold_compression_m must be within the squeeze "
                             f"(above 0, at most target_compression_m = "
                             f"{self.target_compression_m * 1e3:g} mm), got "
                             f"{self.hold_compression_m * 1e3:g} mm")
        if self.force_hold_settle_s >= self.force_hold_s:
            raise ValueError(f"SessionConfig.force_hold_settle_s ({self.force_hold_settle_s:g} "
                             f"s) must be shorter than force_hold_s ({self.force_hold_s:g} s)")
        if self.contact_force_n >= self.force_limit_n:
            raise ValueError("SessionConfig.contact_force_n must be below force_limit_n")
        if self.zero_tolerance_n >= self.contact_force_n:
            raise ValueError("SessionConfig.zero_tolerance_n must be below contact_force_n (a "
                             "sensor off by that much would read as contact at once)")
        if self.load_check_ratio >= 1:
            raise ValueError(f"SessionConfig.load_check_ratio is a fraction (0-1), got "
                             f"{self.load_check_ratio}")
        if len(self.home_joint_rad) != 4 or not all(math.isfinite(v)
                                                    for v in self.home_joint_rad):
            raise ValueError(f"SessionConfig.home_joint_rad must be 4 finite angles (rad, "
                             f"JOINT_NAMES order), got {self.home_joint_rad}")
        if self.torque_limit > 1:
            raise ValueError(f"SessionConfig.torque_limit is a fraction of stall torque (0-1], "
                             f"got {self.torque_limit}")
