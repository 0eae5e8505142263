"""The one estimation config: gripper geometry, sensors, noise levels, rates and filter options.

A frozen dataclass tree in SI units (metres, radians, pixels, newtons, hertz). The TOML file
is the edge: its keys carry their units (`a_cm`, `alpha_deg`, `sigma_px`, ...) and are
converted once, here, to SI fields (`a_m`, `alpha_rad`, ...). Every bad value raises
`ConfigError` naming the key, the value and what is allowed; unknown keys are errors too (a
typo must not silently fall back to a default).

    [gripper]  L_cm, a_cm, alpha_deg, travel_min_cm, travel_max_cm, k_g_n_per_cm
    [encoder]  counts_per_rev, sigma_counts, rate_hz
    [camera]   width_px, height_px, horizontal_fov_deg, distance_cm, f_over_d_px_per_cm,
               p0_px, sigma_px, rate_hz
    [force]    sigma_n, rate_hz
    [process]  sigma_cm
    [filter]   kind, estimate_camera_offset, compensate_compliance, gating, gate_probability,
               gate_max_consecutive, camera_offset_sigma0_px, camera_offset_drift_px,
               singularity_epsilon, max_encoder_slope_rad_per_cm, particles,
               encoder_likelihood, seed

The defaults and their derivation are in host/docs/estimation.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..gripper_model import (
    DEFAULT_COUNTS_PER_REV,
    DEFAULT_DISTANCE_M,
    DEFAULT_HEIGHT_PX,
    DEFAULT_HFOV_RAD,
    DEFAULT_SIGMA_COUNTS,
    DEFAULT_WIDTH_PX,
    CameraConfig,
    EncoderConfig,
    GripperConfig,
)
from ..toml_files import read_toml

CM = 1e-2  # metres per centimetre


FILTER_KINDS = ("ekf", "pf")
# Bounds on what a TOML may say. The filters square their noises and multiply gains, so a
# value past 1e100 would overflow a float; nothing physical on this rig comes near it.
LARGEST_MAGNITUDE = 1e100
LARGEST_INTEGER = 2**63 - 1
LARGEST_IMAGE_PX = 100_000
MOST_PARTICLES = 10_000_000  # 80 MB per state array: more is a typo, not a filter
ENCODER_LIKELIHOODS = ("gaussian", "quantised")


class ConfigError(ValueError):
    """A config value is missing, malformed, out of range or unknown; the message names it."""


@dataclass(frozen=True)
class ForceConfig:
    """The FlexiForce reading: noise sigma (N) and sample rate (Hz)."""

    sigma_n: float = 0.05
    rate_hz: float = 1000.0


@dataclass(frozen=True)
class ProcessConfig:
    """Eq. 4's process noise w_t: sigma_m is its standard deviation per filter step, m.

    The default: the servo settles within +-1 count of its goal (uniform), so one step's error
    is the difference of two settles, sqrt(2/3) counts, times 92 um per count at mid travel.
    """

    sigma_m: float = 7.5e-5


@dataclass(frozen=True)
class FilterConfig:
    """Which estimator, and its options.

    kind: "ekf" (`CompressionEKF`) or "pf" (`CompressionParticleFilter`).
    estimate_camera_offset: augment the state with the camera's pixel offset b,
        p = (f/d) x + p0 + b.
    compensate_compliance: the encoder sees x + F/k_g, the jaw (and camera) x.
    gating, gate_probability: reject a measurement whose scalar NIS exceeds the chi-squared
        (1 dof) quantile of this probability.
    gate_max_consecutive: after this many rejections of one sensor in a row its next reading
        is used anyway, so a wrong prior cannot lock a good sensor out (0: never).
    camera_offset_sigma0_px: prior sigma of b, px; camera_offset_drift_px: its random walk per step.
    singularity_epsilon: |x - L| / a is clamped to 1 - epsilon in eqs. 3 and 6.
    max_encoder_slope_rad_per_m: above this |dtheta/dx| the encoder update is skipped.
    particles, encoder_likelihood ("gaussian" or "quantised"), seed: the particle filter's.
    """

    kind: str = "ekf"
    estimate_camera_offset: bool = False
    compensate_compliance: bool = False
    gating: bool = True
    gate_probability: float = 0.9999
    gate_max_consecutive: int = 3
    camera_offset_sigma0_px: float = 10.0
    camera_offset_drift_px: float = 0.01
    singularity_epsilon: float = 1e-6
    max_encoder_slope_rad_per_m: float = 1000.0
    particles: int = 2000
    encoder_likelihood: str = "quantised"
    seed: int = 0


@dataclass(frozen=True)
class EstimationConfig:
    """The whole estimation config; `default()` is the paper's rig, `load_config` reads TOML."""

    gripper: GripperConfig = field(default_factory=GripperConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    force: ForceConfig = field(default_factory=ForceConfig)
    process: ProcessConfig = field(default_factory=ProcessConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        # The loader checks each TOML key; this catches configs built in code (dataclasses.replace).
        for section in (self.gripper, self.encoder, self.camera, self.force, self.process,
                        self.filter):
            for item in dataclasses.fields(section):
                value = getattr(section, item.name)
                if isinstance(value, float) and not math.isfinite(value):
                    raise ConfigError(f"{type(section).__name__}.{item.name} = {value}: "
                                      "must be a finite number")
        gripper = self.gripper
        if gripper.a_m <= 0 or gripper.travel_max_m <= gripper.travel_min_m:
            raise ConfigError(f"GripperConfig: a_m = {gripper.a_m} must be > 0 and travel_max_m "
                              f"= {gripper.travel_max_m} above travel_min_m = "
                              f"{gripper.travel_min_m}")
        if gripper.max_ratio >= 1.0:
            raise ConfigError(f"GripperConfig.a_m = {gripper.a_m} m must exceed max |x - L| = "
                              f"{gripper.max_ratio * gripper.a_m:.6g} m over the travel "
                              "(eq. 3's acos is undefined where |x - L| >= a)")
        if self.filter.kind not in FILTER_KINDS:
            raise ConfigError(f"FilterConfig.kind = {self.filter.kind!r}: allowed {FILTER_KINDS}")

    @classmethod
    def default(cls) -> EstimationConfig:
        """The paper's rig: a 10 cm travel, an MX-28 (4096 counts), a 640x480 C170 at 30 cm."""
        return cls()


# ------------------------------------------------------------------------------- TOML loading
class _Table:
    """One TOML table: typed, range-checked reads that name the key; leftovers are unknown keys."""

    def __init__(self, name: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise ConfigError(f"[{name}] must be a table, got {data!r}")
        self.name = name
        self.data = dict(data)
        self.read: set[str] = set()

    def _raw(self, key: str) -> Any:
        self.read.add(key)
        return self.data.get(key)

    def number(self, key: str, default: float | None, *, minimum: float | None = None,
               above: float | None = None, below: float | None = None,
               maximum: float = LARGEST_MAGNITUDE) -> float | None:
        """A finite float; `minimum` and `maximum` are inclusive, `above`/`below` exclusive.
        Nothing may exceed LARGEST_MAGNITUDE in size: the filters square these values."""
        value = self._raw(key)
        if value is None:
            return default
        where = f"{self.name}.{key} = {value!r}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be a finite number (not NaN or infinity)")
        if minimum is not None and value < minimum:
            raise ConfigError(f"{where}: must be >= {minimum}")
        if above is not None and value <= above:
            raise ConfigError(f"{where}: must be > {above}")
        if below is not None and value >= below:
            raise ConfigError(f"{where}: must be < {below}")
        if abs(value) > maximum:
            raise ConfigError(f"{where}: must be at most {maximum:g} in size")
        return value

    def integer(self, key: str, default: int, *, minimum: int,
                maximum: int = LARGEST_INTEGER) -> int:
        value = self._raw(key)
        if value is None:
            return default
        if (isinstance(value, bool) or not isinstance(value, int) or value < minimum
                or value > maximum):
            raise ConfigError(f"{self.name}.{key} = {value!r}: must be an integer from "
                              f"{minimum} to {maximum}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self._raw(key)
        if value is None:
            return default
        if not isinstance(value, bool):
            raise ConfigError(f"{self.name}.{key} = {value!r}: must be true or false")
        return value

    def choice(self, key: str, default: str, allowed: tuple[str, ...]) -> str:
        value = self._raw(key)
        if value is None:
            return default
        if value not in allowed:
            raise ConfigError(f"{self.name}.{key} = {value!r}: allowed values are "
                              f"{', '.join(repr(a) for a in allowed)}")
        return value

    def refuse_unknown(self) -> None:
        unknown = sorted(set(self.data) - self.read)
        if unknown:
            raise ConfigError(f"unknown key {self.name}.{unknown[0]} = {self.data[unknown[0]]!r}; "
                              f"allowed keys in [{self.name}]: {', '.join(sorted(self.read))}")


def _gripper(table: _Table) -> GripperConfig:
    base = GripperConfig()
    L_cm = table.number("L_cm", base.L_m / CM)
    a_cm = table.number("a_cm", base.a_m / CM, above=0.0)
    travel_min_cm = table.number("travel_min_cm", base.travel_min_m / CM)
    travel_max_cm = table.number("travel_max_cm", base.travel_max_m / CM)
    if travel_max_cm <= travel_min_cm:
        raise ConfigError(f"gripper.travel_max_cm = {travel_max_cm} must be above "
                          f"gripper.travel_min_cm = {travel_min_cm}")
    reach_cm = max(abs(travel_min_cm - L_cm), abs(travel_max_cm - L_cm))
    if a_cm <= reach_cm:
        raise ConfigError(f"gripper.a_cm = {a_cm} must exceed max |x - L| = {reach_cm:g} cm over "
                          f"the travel [{travel_min_cm:g}, {travel_max_cm:g}] cm with L_cm = "
                          f"{L_cm:g} (eq. 3's acos((x - L)/a) is undefined where |x - L| >= a)")
    alpha_deg = table.number("alpha_deg", math.degrees(base.alpha_rad))
    k_g = table.number("k_g_n_per_cm", base.k_g_n_per_m * CM, above=0.0)
    return GripperConfig(L_m=L_cm * CM, a_m=a_cm * CM, alpha_rad=math.radians(alpha_deg),
                         travel_min_m=travel_min_cm * CM, travel_max_m=travel_max_cm * CM,
                         k_g_n_per_m=k_g / CM)


def _encoder(table: _Table) -> EncoderConfig:
    counts = table.integer("counts_per_rev", DEFAULT_COUNTS_PER_REV, minimum=2)
    sigma_counts = table.number("sigma_counts", DEFAULT_SIGMA_COUNTS, above=0.0)
    rate = table.number("rate_hz", EncoderConfig.rate_hz, above=0.0)
    return EncoderConfig(counts_per_rev=counts, sigma_rad=sigma_counts * 2 * math.pi / counts,
                         rate_hz=rate)


def _camera(table: _Table, gripper: GripperConfig) -> CameraConfig:
    width = table.integer("width_px", DEFAULT_WIDTH_PX, minimum=1, maximum=LARGEST_IMAGE_PX)
    height = table.integer("height_px", DEFAULT_HEIGHT_PX, minimum=1, maximum=LARGEST_IMAGE_PX)
    fov_deg = table.number("horizontal_fov_deg", math.degrees(DEFAULT_HFOV_RAD), above=0.0,
                           below=180.0)
    distance_cm = table.number("distance_cm", DEFAULT_DISTANCE_M / CM, above=0.0)
    derived = width / 2 / math.tan(math.radians(fov_deg) / 2) / (distance_cm * CM)
    # A calibrated f/d (px per cm) overrides the pinhole value from the field of view.
    f_over_d_cm = table.number("f_over_d_px_per_cm", derived * CM, above=0.0)
    f_over_d = f_over_d_cm / CM
    midpoint = (gripper.travel_min_m + gripper.travel_max_m) / 2
    p0 = table.number("p0_px", width / 2 - f_over_d * midpoint)
    # a noise wider than the image says nothing of where the marker is
    sigma = table.number("sigma_px", CameraConfig.sigma_px, above=0.0, maximum=width)
    rate = table.number("rate_hz", CameraConfig.rate_hz, above=0.0)
    return CameraConfig(width_px=width, height_px=height,
                        horizontal_fov_rad=math.radians(fov_deg), distance_m=distance_cm * CM,
                        f_over_d_px_per_m=f_over_d, p0_px=p0, sigma_px=sigma, rate_hz=rate)


def _force(table: _Table) -> ForceConfig:
    return ForceConfig(sigma_n=table.number("sigma_n", ForceConfig.sigma_n, above=0.0),
                       rate_hz=table.number("rate_hz", ForceConfig.rate_hz, above=0.0))


def _process(table: _Table) -> ProcessConfig:
    return ProcessConfig(sigma_m=table.number("sigma_cm", ProcessConfig.sigma_m / CM,
                                              above=0.0) * CM)


def _filter(table: _Table) -> FilterConfig:
    base = FilterConfig()
    return FilterConfig(
        kind=table.choice("kind", base.kind, FILTER_KINDS),
        estimate_camera_offset=table.boolean("estimate_camera_offset", base.estimate_camera_offset),
        compensate_compliance=table.boolean("compensate_compliance", base.compensate_compliance),
        gating=table.boolean("gating", base.gating),
        gate_probability=table.number("gate_probability", base.gate_probability, above=0.0,
                                      below=1.0),
        gate_max_consecutive=table.integer("gate_max_consecutive", base.gate_max_consecutive,
                                           minimum=0),
        camera_offset_sigma0_px=table.number("camera_offset_sigma0_px",
                                             base.camera_offset_sigma0_px, above=0.0),
        camera_offset_drift_px=table.number("camera_offset_drift_px",
                                            base.camera_offset_drift_px, above=0.0),
        singularity_epsilon=table.number("singularity_epsilon", base.singularity_epsilon,
                                         above=0.0, below=0.5),
        max_encoder_slope_rad_per_m=table.number(
            "max_encoder_slope_rad_per_cm", base.max_encoder_slope_rad_per_m * CM, above=0.0) / CM,
        particles=table.integer("particles", base.particles, minimum=10,
                                maximum=MOST_PARTICLES),
        encoder_likelihood=table.choice("encoder_likelihood", base.encoder_likelihood,
                                        ENCODER_LIKELIHOODS),
        seed=table.integer("seed", base.seed, minimum=0),
    )


SECTIONS = ("gripper", "encoder", "camera", "force", "process", "filter")


def config_from_dict(data: dict[str, Any]) -> EstimationConfig:
    """Build the config from parsed TOML (edge units); missing keys take the defaults."""
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]; allowed sections: "
                          f"{', '.join(SECTIONS)}")
    tables = {name: _Table(name, data.get(name, {})) for name in SECTIONS}
    gripper = _gripper(tables["gripper"])
    config = EstimationConfig(
        gripper=gripper,
        encoder=_encoder(tables["encoder"]),
        camera=_camera(tables["camera"], gripper),
        force=_force(tables["force"]),
        process=_process(tables["process"]),
        filter=_filter(tables["filter"]),
    )
    for table in tables.values():
        table.refuse_unknown()
    return config


def config_to_dict(config: EstimationConfig) -> dict[str, Any]:
    """The config as TOML tables in the file's units: `config_from_dict` reads it back."""
    g, e, c, f, p, k = (config.gripper, config.encoder, config.camera, config.force,
                        config.process, config.filter)
    return {
        "gripper": {"L_cm": g.L_m / CM, "a_cm": g.a_m / CM,
                    "alpha_deg": math.degrees(g.alpha_rad), "travel_min_cm": g.travel_min_m / CM,
                    "travel_max_cm": g.travel_max_m / CM, "k_g_n_per_cm": g.k_g_n_per_m * CM},
        "encoder": {"counts_per_rev": e.counts_per_rev,
                    "sigma_counts": e.sigma_rad / e.count_rad, "rate_hz": e.rate_hz},
        "camera": {"width_px": c.width_px, "height_px": c.height_px,
                   "horizontal_fov_deg": math.degrees(c.horizontal_fov_rad),
                   "distance_cm": c.distance_m / CM,
                   "f_over_d_px_per_cm": c.f_over_d_px_per_m * CM, "p0_px": c.p0_px,
                   "sigma_px": c.sigma_px, "rate_hz": c.rate_hz},
        "force": {"sigma_n": f.sigma_n, "rate_hz": f.rate_hz},
        "process": {"sigma_cm": p.sigma_m / CM},
        "filter": {"kind": k.kind, "estimate_camera_offset": k.estimate_camera_offset,
                   "compensate_compliance": k.compensate_compliance, "gating": k.gating,
                   "gate_probability": k.gate_probability,
                   "gate_max_consecutive": k.gate_max_consecutive,
                   "camera_offset_sigma0_px": k.camera_offset_sigma0_px,
                   "camera_offset_drift_px": k.camera_offset_drift_px,
                   "singularity_epsilon": k.singularity_epsilon,
                   "max_encoder_slope_rad_per_cm": k.max_encoder_slope_rad_per_m * CM,
                   "particles": k.particles, "encoder_likelihood": k.encoder_likelihood,
                   "seed": k.seed},
    }


def load_config(path: str | Path) -> EstimationConfig:
    """Read an estimation TOML file; `ConfigError` names any bad or unknown key."""
    path = Path(path)
    data = read_toml(path, ConfigError, "the estimation config")
    try:
        return config_from_dict(data)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None
