"""`SimWorld`: what the simulated rigs simulate, apart from how their drivers reach it.

The object between the jaws (an eq. 7 sponge in series with the gripper's compliance,
`grasp_contact.sponge_contact`), where it sits on the table, and the truth log a session is
scored against. Both simulated rigs use it: the fast one (`session.rigs.sim_rig.SimRig`, in-process
transports on a simulated clock) and the real-time one (`stiffgrip emulate rig`, its own
process behind ptys and camera streams on the wall clock). It knows nothing of either: it is
asked, at a time and a servo angle, what the object does.

What is between the jaws is the sponge, a rigid metal block (what `stiffgrip calibrate
gripper` squeezes: `rigid_contact`) or nothing (`place_object`), and a weight may rest on the
FlexiForce (`load_on_sensor_n`, for `stiffgrip calibrate force`). A world file's truth
(`sim.world_file.WorldTruth`) makes one with `SimWorld.of_truth`.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import threading
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..estimation.config import EstimationConfig
from ..gripper_model import angle_to_jaw
from ..kinematics import ArmGeometry, forward
from .grasp_contact import GripContact, object_contact, sponge_contact
from .object_laws import LoadingCurve
from .object_truth import ObjectTruth, scoring_curve
from .sponge import Sponge
from .world_file import WorldTruth

SPONGE, RIGID, NO_OBJECT = "sponge", "rigid", "none"
OBJECT_KINDS = (SPONGE, RIGID, NO_OBJECT)


@dataclass(frozen=True)
class SimRigParams:
    """The simulated rig's hidden truth.

    sponge: the object (eq. 7 by default, contact at 60 mm of travel); target_pose_rad: the
    arm pose (JOINT_NAMES order, rad) whose grasp point is where the object sits;
    force_noise_n: the FlexiForce's noise, N; seed: every random draw.
    block_size_m: the red block's (x, y, z) extent in the base frame, m (the stereo cameras
        see it; its centre is the grasp point).
    stereo_look_at_m: where the downward stereo pair points (base frame, m): above the
        workspace, so that the block is well inside both views.
    front_jitter_px: the front camera's marker noise, px (vibration, rolling shutter and
        detector noise together; None: the estimation config's camera sigma_px, so the
        filter's model of the camera is right).
    vision: the rig has its cameras (the front camera for the EKF, the stereo pair to locate
        the block); False: encoder-only estimation and the target's place from the truth.
    object: the catalogue object the sponge was made from (`with_object`; None: the
        sponge is whatever `sponge` says, eq. 7 by default).
    """

    sponge: Sponge = field(default_factory=Sponge)
    target_pose_rad: tuple[float, float, float, float] = (0.5, 0.6, 0.9, 0.07)
    force_noise_n: float = 0.05
    seed: int = 0
    block_size_m: tuple[float, float, float] = (0.04, 0.04, 0.04)
    stereo_look_at_m: tuple[float, float, float] = (0.22, 0.12, 0.0)
    front_jitter_px: float | None = None
    vision: bool = True
    object: ObjectTruth | None = None


def with_object(params: SimRigParams, truth: ObjectTruth) -> SimRigParams:
    """params with truth between the jaws: its law and its size's contact (from the
    nominal sponge's), its damage schedule kept."""
    base = dataclasses.replace(Sponge(), change_time_s=params.sponge.change_time_s,
                               change_factor=params.sponge.change_factor)
    return dataclasses.replace(params, sponge=truth.sponge(base), object=truth)


def object_document(params: SimRigParams) -> dict[str, object]:
    """What summary.json records of the object ("object"): the catalogue object's truth,
    or for a sponge made otherwise its polynomial law."""
    if params.object is not None:
        return params.object.to_json()
    return {"name": "sponge", "source": "rig", "scale": 1.0, "size_offset_m": 0.0,
            "defect": None, "defect_fraction": None, "stiffness_factor": 1.0,
            "law": {"kind": "polynomial",
                    "coefficients_si": list(params.sponge.law.coefficients_si)}}


@dataclass
class TruthLog:
    """What really happened, at every force sample: t (s), compression (m), force (N),
    and the jaw's travel (m); target_m: where the object's grasp point really is (m, base
    frame; None until a rig places it)."""

    t_s: list[float] = field(default_factory=list)
    compression_m: list[float] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)
    x_jaw_m: list[float] = field(default_factory=list)
    target_m: np.ndarray | None = None

    @property
    def max_force_n(self) -> float:
        return max(self.force_n, default=0.0)

    def compression_at(self, t_s: np.ndarray) -> np.ndarray:
        """The true compression (m) at times t_s (s), interpolated between samples."""
        return np.interp(t_s, np.asarray(self.t_s), np.asarray(self.compression_m))

    def scoring_curve(self, sponge: Sponge) -> LoadingCurve:
        """What a session's fit on sponge is scored against (`object_truth.scoring_curve`)."""
        return scoring_curve(sponge, self.t_s, self.compression_m)

    def x_jaw_at(self, t_s: float) -> float | None:
        """The jaw's travel (m) at the last sample at or before t_s (s); None before any
        (the samples are logged in time order)."""
        k = bisect.bisect_right(self.t_s, t_s) - 1
        return self.x_jaw_m[k] if k >= 0 else None


class ServoMount(Protocol):
    """How a servo turns its joint: theta = direction * servo angle + offset_rad (rad); a bus
    config's `ServoConfig` and a world's `world_file.Mount` both say it."""

    @property
    def direction(self) -> int: ...

    @property
    def offset_rad(self) -> float: ...


def rigid_contact(x_motor_m: float, face_m: float, k_g_n_per_m: float) -> GripContact:
    """A rigid block whose face is at jaw travel face_m (m), the motor side at x_motor_m (m):
    past the face only the gripper bends, F = k_g (x_motor - face), and the jaw stays at the
    face (the law `calibration.rigid_block` simulates with an infinitely stiff block)."""
    if x_motor_m <= face_m:
        return GripContact(x_motor_m, 0.0, 0.0)
    return GripContact(face_m, 0.0, k_g_n_per_m * (x_motor_m - face_m))


def truth_params(world: WorldTruth, *, vision: bool = True,
                 front_jitter_px: float | None = None) -> SimRigParams:
    """The parameters of a world file's truth (its object, noise, seed and block)."""
    return SimRigParams(sponge=world.sponge, force_noise_n=world.force_noise_n, seed=world.seed,
                        block_size_m=world.block_size_m, front_jitter_px=front_jitter_px,
                        vision=vision)


def truth_config(world: WorldTruth) -> EstimationConfig:
    """The estimation config that is TRUE of a world: its gripper's four-bar and k_g, its
    front camera's eq. 2. The world's devices follow it; nothing hands it to the host."""
    return dataclasses.replace(EstimationConfig.default(), gripper=world.gripper,
                               camera=world.front.camera)


class SimWorld:
    """The simulated object, its place and the truth.

    params: the hidden truth; config: the estimation config (the gripper's geometry and k_g);
    gripper_servo: how the gripper servo turns its joint (a `ServoMount`).
    Thread-safe: a real-time rig asks from its emulator threads.
    """

    def __init__(self, params: SimRigParams, config: EstimationConfig,
                 gripper_servo: ServoMount) -> None:
        self.params = params
        self.config = config
        self.gripper_servo = gripper_servo
        self.truth = TruthLog()
        # The object goes between the jaws the first time they are open wider than its face
        # (at power-up the MX-28 sits at 0 rad, past the sponge's face), as a person places it.
        self.object_kind = SPONGE
        self.object_placed = False
        self.load_on_sensor_n = 0.0  # a weight resting on the FlexiForce (N)
        self._lock = threading.Lock()
        self._last_contact: tuple[object, GripContact] = (None, GripContact(0.0, 0.0, 0.0))
        # A model with a memory (viscoelastic, hysteresis): its state, advanced by every
        # contact asked for, under its own lock (the rig's threads all ask).
        self._model_lock = threading.Lock()
        self._model_state = self._fresh_model_state()

    def _fresh_model_state(self) -> object:
        model = self.params.sponge.model
        return None if model is None else model.initial_state()

    @classmethod
    def of_truth(cls, world: WorldTruth, *, vision: bool = True,
                 front_jitter_px: float | None = None) -> SimWorld:
        """The world of a world file: its true gripper (four-bar, k_g) and gripper mount, its
        object, noise and seed, the block at its centre; as it comes out of the boxes,
        nothing between the jaws and nothing on the sensor."""
        sim = cls(truth_params(world, vision=vision, front_jitter_px=front_jitter_px),
                  truth_config(world), world.mounts["gripper"])
        sim.place_target(np.asarray(world.block_center_m, dtype=float))
        sim.object_kind = NO_OBJECT
        return sim

    def place_object(self, kind: str) -> None:
        """What a person puts between the jaws (one of OBJECT_KINDS). It goes in the first
        time the jaws are open wider than its face; until then (and for "none") the jaws
        close on nothing."""
        if kind not in OBJECT_KINDS:
            raise ValueError(f"object {kind!r}: use one of {', '.join(OBJECT_KINDS)}")
        self.object_placed = False
        self.object_kind = kind
        with self._model_lock:
            self._model_state = self._fresh_model_state()  # a fresh object, at rest

    def joint_angle_rad(self, servo_angle_rad: float) -> float:
        """The gripper joint's theta (rad, eq. 3) at a servo shaft angle (rad)."""
        servo = self.gripper_servo
        return servo.direction * servo_angle_rad + servo.offset_rad

    def contact(self, servo_angle_rad: float, t_s: float) -> GripContact:
        """The jaw, the compression and the force at a shaft angle (rad) and time (s)."""
        x_motor = float(angle_to_jaw(self.joint_angle_rad(servo_angle_rad), self.config.gripper))
        kind = self.object_kind
        if kind == NO_OBJECT:
            return GripContact(x_motor, 0.0, 0.0)
        sponge = self.params.sponge
        if not self.object_placed:
            if x_motor >= sponge.contact_m:
                return GripContact(x_motor, 0.0, 0.0)
            self.object_placed = True
        if kind == RIGID:  # a metal block as wide as the sponge
            return rigid_contact(x_motor, sponge.contact_m, self.config.gripper.k_g_n_per_m)
        k_g = self.config.gripper.k_g_n_per_m
        if sponge.model is not None and sponge.model.stateful:
            # Never cached: the same jaw gives another force as the object relaxes or turns
            # from loading to unloading.
            with self._model_lock:
                contact, self._model_state = object_contact(x_motor, t_s, sponge,
                                                            self._model_state, k_g)
            return contact
        # The servo holds still between steps, so the force board asks the same question at
        # most of its 1 kHz samples: the answer is kept (the bisection costs ~20 us).
        key = (x_motor, sponge, sponge.law_at(t_s), sponge.scale_at(t_s))
        last_key, last_contact = self._last_contact
        if key == last_key:
            return last_contact
        if sponge.model is not None:
            contact, _ = object_contact(x_motor, t_s, sponge, None, k_g)
        else:
            contact = sponge_contact(x_motor, t_s, sponge, k_g)
        self._last_contact = (key, contact)  # one assignment: the rig's threads share it
        return contact

    def soften(self, at_s: float, factor: float) -> None:
        """From at_s (s, the rig's clock) on, every force of the object's law is scaled by
        factor (0.7: 30% softer): damage."""
        sponge = dataclasses.replace(self.params.sponge, change_time_s=at_s,
                                     change_factor=factor)
        self.params = dataclasses.replace(self.params, sponge=sponge)

    def object_document(self) -> dict[str, object]:
        """`object_document` of the params; for a viscoelastic object also
        `relaxation_time_in_grip_s`: the time constant its force relaxes with when held by
        this gripper (k_g) at the deepest compression logged (s; None before any;
        `ViscoelasticLaw.series_relaxation_time_s`)."""
        document = object_document(self.params)
        in_grip = getattr(self.params.sponge.model, "series_relaxation_time_s", None)
        if in_grip is not None:
            with self._lock:
                deepest = max(self.truth.compression_m, default=0.0)
            document["relaxation_time_in_grip_s"] = (
                in_grip(deepest, self.config.gripper.k_g_n_per_m) if deepest > 0 else None)
        return document

    def shaft_torque_nm(self, servo_angle_rad: float, t_s: float) -> float:
        """The object's push on the gripper's shaft (N m, servo frame): F through eq. 3's lever."""
        g = self.config.gripper
        theta = self.joint_angle_rad(servo_angle_rad)
        force = self.contact(servo_angle_rad, t_s).force_n
        # dx/dtheta = -a sin(theta + alpha): a closing force F pushes theta up (opening).
        return self.gripper_servo.direction * force * g.a_m * math.sin(theta + g.alpha_rad)

    def sample_force(self, servo_angle_rad: float, t_s: float) -> float:
        """The contact force (N) the FlexiForce feels at t_s (s); logged as truth."""
        contact = self.contact(servo_angle_rad, t_s)
        with self._lock:
            truth = self.truth
            truth.t_s.append(t_s)
            truth.compression_m.append(contact.compression_m)
            truth.force_n.append(contact.force_n)
            truth.x_jaw_m.append(contact.x_jaw_m)
        return contact.force_n

    def target_position_m(self, arm_geometry: ArmGeometry) -> np.ndarray:
        """Where the object's grasp point is (m, base frame): the truth a locator estimates.
        The red block's centre sits there; the truth log keeps it for scoring."""
        position = forward(np.asarray(self.params.target_pose_rad, dtype=float), arm_geometry)
        self.place_target(position)
        return position

    def place_target(self, position_m: np.ndarray) -> None:
        """The object's grasp point (m, base frame), kept in the truth log for scoring."""
        self.truth.target_m = np.asarray(position_m, dtype=float)

    def truth_copy(self) -> TruthLog:
        """The truth so far, copied (safe while the rig's threads go on logging)."""
        with self._lock:
            truth = self.truth
            return TruthLog(list(truth.t_s), list(truth.compression_m), list(truth.force_n),
                            list(truth.x_jaw_m),
                            None if truth.target_m is None else truth.target_m.copy())

    def latest(self) -> tuple[float, float, float, float] | None:
        """The last force sample's truth: t (s), compression (m), force (N), jaw travel (m);
        None before the first."""
        with self._lock:
            truth = self.truth
            if not truth.t_s:
                return None
            return (truth.t_s[-1], truth.compression_m[-1], truth.force_n[-1],
                    truth.x_jaw_m[-1])

    def jaw_since(self, t_s: float) -> list[tuple[float, float]]:
        """The jaw's true travel logged after t_s (s), as (t_s, x_m) pairs."""
        with self._lock:
            truth = self.truth
            start = bisect.bisect_right(truth.t_s, t_s)
            return list(zip(truth.t_s[start:], truth.x_jaw_m[start:], strict=True))

    def forget_before(self, t_s: float) -> None:
        """Drop the truth logged before t_s (s): a rig that serves for hours keeps a window."""
        with self._lock:
            truth = self.truth
            k = bisect.bisect_left(truth.t_s, t_s)
            if k:
                for column in (truth.t_s, truth.compression_m, truth.force_n, truth.x_jaw_m):
                    del column[:k]

    def x_jaw_at(self, t_s: float) -> float | None:
        """The jaw's true travel (m) at time t_s (s): what the front camera sees."""
        with self._lock:
            return self.truth.x_jaw_at(t_s)
