"""A simulated grasp session's raw streams: the sponge squeezed, recorded at the rig's rates.

The jaw follows a `SqueezeProfile` against a `Sponge`; the motor (and its encoder) sits F/k_g
further closed, as the jaw bends under the grasp force. The streams (`Recording`):

- commands at command_rate_hz: u = the motor's displacement since the previous command, m;
- encoder at encoder_rate_hz: eq. 3's angle of the motor position, rounded to whole counts;
- camera at camera_rate_hz: eq. 2's pixel of the jaw plus N(0, sigma_px^2) (the config's);
  with `camera_on_command_grid` a frame is stamped at the first command tick after it was
  taken (a host polling at the command rate), otherwise at its own time j / rate;
  frames inside `camera_dropout_s` (start, end) have no marker;
- force at force_rate_hz: the full FlexiForce chain (`sponge.ForceMeasurement`, its noise
  worth `force.sigma_n`) or, with `force_chain=False`, the true force plus N(0, sigma_n^2)
  (fast, for long benches).

Every random draw comes from generators seeded from `seed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stiffgrip.estimation.config import EstimationConfig
from stiffgrip.estimation.recording import Recording
from stiffgrip.gripper_model import jaw_to_angle, jaw_to_pixel

from .sponge import ForceMeasurement, Sponge, SqueezeProfile


@dataclass(frozen=True)
class SqueezeRates:
    """Stream rates, Hz (rig defaults); encoder_rate_hz None: no encoder stream."""

    force_rate_hz: float = 1000.0
    encoder_rate_hz: float | None = 100.0
    camera_rate_hz: float = 30.0
    command_rate_hz: float = 100.0

    def __post_init__(self) -> None:
        for name in ("force_rate_hz", "encoder_rate_hz", "camera_rate_hz", "command_rate_hz"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive rate in Hz, got {value}")


@dataclass(frozen=True, eq=False)
class SimulatedSqueeze:
    """The recording and the truth behind it.

    force_true_n: the sponge's true force at each force reading's time, N.
    """

    recording: Recording
    sponge: Sponge
    profile: SqueezeProfile
    force_true_n: np.ndarray

    def jaw_true_m(self, t_s: np.ndarray) -> np.ndarray:
        """The true jaw travel at times t_s (s), m."""
        return np.array([self.sponge.contact_m + self.profile.compression_m(t) for t in t_s])

    def compression_true_m(self, t_s: np.ndarray) -> np.ndarray:
        """The true compression (jaw travel since contact, negative before) at t_s (s), m."""
        return self.jaw_true_m(t_s) - self.sponge.contact_m


def _ticks(duration_s: float, rate_hz: float) -> np.ndarray:
    # t < duration, as k / rate rather than a running sum of 1 / rate: exact multiples, no drift.
    return np.arange(math.ceil(duration_s * rate_hz - 1e-9)) / rate_hz


def simulate_squeeze_recording(sponge: Sponge, profile: SqueezeProfile,
                               estimation: EstimationConfig, seed: int,
                               rates: SqueezeRates | None = None, *,
                               force_chain: bool = True, camera_on_command_grid: bool = False,
                               camera_dropout_s: tuple[float, float] | None = None,
                               ) -> SimulatedSqueeze:
    """Squeeze the sponge along the profile and record every stream (module docstring)."""
    rates = rates or SqueezeRates()
    rng = np.random.default_rng(seed)
    gripper, camera, encoder = estimation.gripper, estimation.camera, estimation.encoder
    duration_s = profile.duration_s

    def jaw_m(t_s: float) -> float:
        return sponge.contact_m + profile.compression_m(t_s)

    def motor_m(t_s: float) -> float:
        jaw = jaw_m(t_s)
        return jaw + sponge.force_n(t_s, jaw) / gripper.k_g_n_per_m

    command_t_s = _ticks(duration_s, rates.command_rate_hz)
    command_motor_m = np.array([motor_m(t) for t in command_t_s])
    command_u_m = np.diff(command_motor_m, prepend=command_motor_m[0])

    encoder_stream: tuple = ()
    if rates.encoder_rate_hz is not None:
        encoder_t_s = _ticks(duration_s, rates.encoder_rate_hz)
        angle = jaw_to_angle(np.array([motor_m(t) for t in encoder_t_s]), gripper)
        encoder_stream = (encoder_t_s, np.round(angle / encoder.count_rad) * encoder.count_rad)

    frame_t_s = _ticks(duration_s, rates.camera_rate_hz)
    if camera_on_command_grid:
        # The first command tick at or after each frame; one frame per tick at most.
        tick = np.ceil(frame_t_s * rates.command_rate_hz - 1e-9).astype(int)
        tick, first = np.unique(tick[tick < len(command_t_s)], return_index=True)
        frame_t_s = frame_t_s[first]
        stamp_t_s = command_t_s[tick]
    else:
        stamp_t_s = frame_t_s
    p_px = (jaw_to_pixel(np.array([jaw_m(t) for t in frame_t_s]), camera)
            + rng.normal(0.0, camera.sigma_px, len(frame_t_s)))
    found = np.ones(len(frame_t_s), dtype=bool)
    if camera_dropout_s is not None:
        found &= ~((stamp_t_s >= camera_dropout_s[0]) & (stamp_t_s < camera_dropout_s[1]))
    p_px[~found] = np.nan

    force_t_s = _ticks(duration_s, rates.force_rate_hz)
    force_true_n = np.array([sponge.force_n(t, jaw_m(t)) for t in force_t_s])
    if force_chain:
        sensor = ForceMeasurement.with_noise(estimation.force.sigma_n, seed=seed + 1)
        force_read_n = np.array([sensor.read_n(float(t), float(f))
                                 for t, f in zip(force_t_s, force_true_n, strict=True)])
    else:
        noise = np.random.default_rng(seed + 2).normal(0.0, estimation.force.sigma_n,
                                                       len(force_t_s))
        force_read_n = force_true_n + noise

    recording = Recording.from_streams(
        force=(force_t_s, force_read_n), encoder=encoder_stream,
        camera=(stamp_t_s, p_px, found), commands=(command_t_s, command_u_m),
    )
    return SimulatedSqueeze(recording=recording, sponge=sponge, profile=profile,
                            force_true_n=force_true_n)
