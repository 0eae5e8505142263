"""A reference as a TOML file: `write_reference` and `read_reference` (validated).

Compressions are in mm (the file is an edge), every other value in its feature's SI unit,
named beside it; the layout is in host/docs/inspection.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from ..toml_files import read_toml
from .errors import InspectionError
from .features import FEATURES, UNITS, FeatureSettings
from .reference import Envelope, Reference, Tolerance

FORMAT = "stiffgrip.reference"
FORMAT_VERSION = 1
_TOLERANCE_NUMBERS = ("mean", "part_spread", "fit_sigma", "spread", "k", "lower", "upper")


def reference_to_toml(reference: Reference) -> dict[str, Any]:
    settings = reference.settings
    envelope = reference.envelope
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "object": reference.object_name, "created_utc": reference.created_utc,
        "false_reject_risk": reference.false_reject_risk, "runs": list(reference.runs),
        "features": {"compression_mm": settings.compression_m * 1e3,
                     "curve_window_mm": [value * 1e3 for value in settings.curve_window_m],
                     "curve_points": settings.curve_points, "degree": settings.degree},
        "tolerances": {name: {"unit": tolerance.unit,
                              **{key: getattr(tolerance, key) for key in _TOLERANCE_NUMBERS}}
                       for name, tolerance in reference.tolerances.items()},
        "curve": {"compression_mm": (envelope.compression_m * 1e3).tolist(),
                  "mean_n": envelope.mean_n.tolist(), "lower_n": envelope.lower_n.tolist(),
                  "upper_n": envelope.upper_n.tolist(), "k": envelope.k},
        "not_used": dict(reference.not_used),
    }


def write_reference(path: str | Path, reference: Reference) -> Path:
    """Write the reference to path (its folder must exist)."""
    path = Path(path)
    path.write_text(tomli_w.dumps(reference_to_toml(reference)), encoding="utf-8")
    return path


class _Table:
    """Typed reads of one TOML table; every failure names the file and the key."""

    def __init__(self, path: Path, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise InspectionError(f"{path}: {where or 'the file'} must be a table; learn the "
                                  "reference again (stiffgrip reference learn)")
        self.path, self.data, self.where = path, data, where

    def _fail(self, key: str, what: str) -> InspectionError:
        name = f"{self.where}.{key}" if self.where else key
        return InspectionError(f"{self.path}: {name} {what}; learn the reference again "
                               "(stiffgrip reference learn) or fix it")

    def get(self, key: str) -> Any:
        if key not in self.data:
            raise self._fail(key, "is missing")
        return self.data[key]

    def number(self, key: str) -> float:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise self._fail(key, f"must be a number, not {value!r}")
        return float(value)

    def text(self, key: str) -> str:
        value = self.get(key)
        if not isinstance(value, str):
            raise self._fail(key, f"must be a string, not {value!r}")
        return value

    def numbers(self, key: str, length: int | None = None) -> np.ndarray:
        value = self.get(key)
        if not (isinstance(value, list) and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value)) or (length is not None and len(value) != length):
            size = f"{length} " if length is not None else ""
            raise self._fail(key, f"must be a list of {size}numbers")
        return np.array(value, float)

    def table(self, key: str) -> _Table:
        name = f"{self.where}.{key}" if self.where else key
        return _Table(self.path, self.get(key), name)


def read_reference(path: str | Path) -> Reference:
    """The reference in the TOML file at path; InspectionError (one line) if it is not one."""
    path = Path(path)
    try:
        data = read_toml(path, InspectionError, "the reference")
    except InspectionError as error:
        raise InspectionError(f"{error}; give a reference `stiffgrip reference learn` wrote"
                              ) from None
    top = _Table(path, data, "")
    if top.data.get("format") != FORMAT:
        raise InspectionError(f"{path} is not a stiffgrip reference (format is not "
                              f"\"{FORMAT}\"); give a file `stiffgrip reference learn` wrote")
    if top.get("format_version") != FORMAT_VERSION:
        raise InspectionError(f"{path}: format_version {top.get('format_version')!r} is not "
                              f"{FORMAT_VERSION}; learn the reference again with this version")
    features = top.table("features")
    window = features.numbers("curve_window_mm", 2) / 1e3
    points, degree = features.get("curve_points"), features.get("degree")
    try:
        settings = FeatureSettings(features.number("compression_mm") / 1e3,
                                   (float(window[0]), float(window[1])), points, degree)
    except (InspectionError, TypeError) as error:
        raise InspectionError(f"{path}: [features] {error}") from None
    tolerances = {}
    for name in top.table("tolerances").data:
        if name not in FEATURES:
            raise InspectionError(f"{path}: tolerances.{name} is not a feature (one of "
                                  f"{', '.join(FEATURES)})")
        table = top.table("tolerances").table(name)
        tolerances[name] = Tolerance(name, UNITS[name],
                                     *(table.number(key) for key in _TOLERANCE_NUMBERS))
    curve = top.table("curve")
    compression = curve.numbers("compression_mm") / 1e3
    size = len(compression)
    envelope = Envelope(compression, curve.numbers("mean_n", size),
                        curve.numbers("lower_n", size), curve.numbers("upper_n", size),
                        curve.number("k"))
    runs = top.get("runs")
    if not (isinstance(runs, list) and all(isinstance(run, str) for run in runs)):
        raise InspectionError(f"{path}: runs must be a list of run folders")
    not_used = {str(key): str(value) for key, value in top.table("not_used").data.items()}
    return Reference(top.text("object"), settings, top.number("false_reject_risk"),
                     tuple(runs), tolerances, envelope, not_used,
                     str(top.data.get("created_utc", "")))
