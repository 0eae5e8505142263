"""The object catalogue: the simulated objects' true laws, natural variation and defects.

The catalogue ships with the package (`objects.toml` beside this module); a user's own file
holds one table in the same form (`load_object_choice`). Lengths and forces are in the TOML's
units (mm, cm, N; the file's header says which key is which) and SI from here on. Every
error is one line naming the file, the key and what to write (`ObjectCatalogueError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from ..estimation.stiffness import StiffnessCurve
from ..toml_files import TOMLDecodeError, loads, read_toml
from .object_laws import ExponentialLaw, HysteresisLaw, ObjectLaw, PolynomialLaw, ViscoelasticLaw

CATALOGUE_RESOURCE = "objects.toml"
DEFAULT_OBJECT = "sponge"
MM, CM = 1e-3, 1e-2
LAW_KEYS = {
    "polynomial": ("law_n_per_cm",),
    "exponential": ("k_n_per_cm", "c0_mm", "touch_force_n"),
    "viscoelastic": ("instant_law_n_per_cm", "equilibrium_ratio", "relaxation_time_s"),
    "hysteresis": ("loading_law_n_per_cm", "unloading_exponent"),
}
COMMON_KEYS = ("description", "law", "scale_sigma", "size_range_mm", "softer", "harder")
DEFAULT_SCALE_SIGMA = 0.05
DEFAULT_SIZE_RANGE_M = 5e-3
DEFAULT_SOFTER = (0.2, 0.4)
DEFAULT_HARDER = (0.25, 0.5)


class ObjectCatalogueError(ValueError):
    """An object cannot be loaded; the message names the file, the key and what to write."""


@dataclass(frozen=True)
class ObjectSpec:
    """One catalogue entry.

    name: its table's name; law: its nominal true law (SI); description: one line.
    scale_sigma: a good part's stiffness scale ~ N(1, scale_sigma); size_range_m: its size
    offset is uniform within +-size_range_m (m); softer, harder: a defect changes the
    stiffness by a fraction drawn uniformly from this (low, high) range, down or up.
    source: the file it came from (None: the package's catalogue).
    """

    name: str
    law: ObjectLaw
    description: str = ""
    scale_sigma: float = DEFAULT_SCALE_SIGMA
    size_range_m: float = DEFAULT_SIZE_RANGE_M
    softer: tuple[float, float] = DEFAULT_SOFTER
    harder: tuple[float, float] = DEFAULT_HARDER
    source: str | None = None


class _Entry:
    """Typed access to one object table, with errors naming the file and the key."""

    def __init__(self, where: str, name: str, data: Any) -> None:
        self.where, self.name = where, name
        if not isinstance(data, dict):
            raise self.error(f"[{name}] must be a table of an object's keys "
                             "(law = \"polynomial\", law_n_per_cm = [...], ...)")
        self.data = data

    def error(self, message: str) -> ObjectCatalogueError:
        return ObjectCatalogueError(f"{self.where}: {message}")

    def key(self, key: str) -> str:
        return f"{self.name}.{key}"

    def number(self, key: str, default: float | None = None, *, high: float = math.inf,
               zero: bool = False, what: str = "a positive number") -> float:
        """entry[key], a finite number in (0, high), or [0, high) if zero is allowed."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(f"{self.key(key)} is missing: write {what}")
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not math.isfinite(value) or not (value >= 0 if zero else value > 0) or \
                not value < high:
            raise self.error(f"{self.key(key)} = {value!r}: write {what}")
        return float(value)

    def polynomial(self, key: str) -> StiffnessCurve:
        value = self.data.get(key)
        example = "e.g. [21.7263, 19.2486, 5.7681, 0.1519] (N/cm^k, highest power first)"
        if not isinstance(value, list) or not 1 <= len(value) <= 6 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value):
            raise self.error(f"{self.key(key)} = {value!r}: write 1 to 6 numbers, {example}")
        curve = StiffnessCurve.from_cm_n(tuple(float(v) for v in value))
        probe = [k * 1e-4 for k in range(1, 101)]  # 0.1-10 mm, past any session's squeeze
        if min(float(curve.stiffness_n_per_m(x)) for x in probe) < 0 or \
                float(curve.force_n(0.0)) < 0:
            raise self.error(f"{self.key(key)} = {value!r}: the force must not fall as the "
                             "compression grows (0 to 10 mm) nor start below 0 N")
        return curve

    def fraction_range(self, key: str, default: tuple[float, float], high: float
                       ) -> tuple[float, float]:
        value = self.data.get(key, list(default))
        if not isinstance(value, list) or len(value) != 2 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value) or \
                not 0 <= value[0] <= value[1] < high:
            raise self.error(f"{self.key(key)} = {value!r}: write [low, high], two fractions "
                             f"with 0 <= low <= high < {high:g} (e.g. {list(default)})")
        return float(value[0]), float(value[1])


def _law(entry: _Entry) -> ObjectLaw:
    kind = entry.data.get("law")
    if kind not in LAW_KEYS:
        raise entry.error(f"{entry.key('law')} = {kind!r}: write one of "
                          f"{', '.join(repr(k) for k in LAW_KEYS)}")
    if kind == "polynomial":
        return PolynomialLaw(entry.polynomial("law_n_per_cm"))
    if kind == "exponential":
        return ExponentialLaw(entry.number("k_n_per_cm", what="the stiffness at touch in "
                                           "N/cm, a positive number") / CM,
                              entry.number("c0_mm", what="the e-fold compression in mm, a "
                                           "positive number") * MM,
                              entry.number("touch_force_n", 0.0, zero=True,
                                           what="the force at touch in N, 0 or more"))
    if kind == "viscoelastic":
        return ViscoelasticLaw(
            entry.polynomial("instant_law_n_per_cm"),
            entry.number("equilibrium_ratio", high=1.0,
                         what="the relaxed fraction of a step's force, between 0 and 1"),
            entry.number("relaxation_time_s", what="the relaxation time in s, a positive "
                                                   "number"))
    return HysteresisLaw(entry.polynomial("loading_law_n_per_cm"),
                         entry.number("unloading_exponent", what="a positive number (1.5: "
                                       "unloading = loading * (x / x_max)^1.5)"))


def spec_from_table(where: str, name: str, data: Any, source: str | None = None) -> ObjectSpec:
    """One object from its parsed table; where: the file, for messages."""
    entry = _Entry(where, name, data)
    kind = entry.data.get("law")
    allowed = COMMON_KEYS + LAW_KEYS.get(kind if isinstance(kind, str) else "", ())
    unknown = sorted(set(entry.data) - set(allowed))
    if unknown:
        raise entry.error(f"unknown key {entry.key(unknown[0])}; allowed: {', '.join(allowed)}")
    description = entry.data.get("description", "")
    if not isinstance(description, str):
        raise entry.error(f"{entry.key('description')} = {description!r}: write a string")
    law = _law(entry)
    return ObjectSpec(
        name=name, law=law, description=description,
        scale_sigma=entry.number("scale_sigma", DEFAULT_SCALE_SIGMA, high=0.5, zero=True,
                                 what="a fraction from 0 to 0.5 (0.05: 5 % spread)"),
        size_range_m=entry.number("size_range_mm", DEFAULT_SIZE_RANGE_M / MM, high=20.0,
                                  zero=True, what="millimetres from 0 to 20") * MM,
        softer=entry.fraction_range("softer", DEFAULT_SOFTER, 1.0),
        harder=entry.fraction_range("harder", DEFAULT_HARDER, 10.0),
        source=source)


def catalogue_from_text(text: str, where: str, source: str | None = None
                        ) -> dict[str, ObjectSpec]:
    """Every object of a catalogue's TOML text; where: the file, for messages."""
    try:
        data = loads(text)
    except TOMLDecodeError as error:
        raise ObjectCatalogueError(f"{where} is not valid TOML: {error}") from None
    if not data:
        raise ObjectCatalogueError(f"{where} holds no object: write a table such as [mine] "
                                   "with law = \"polynomial\" and law_n_per_cm = [...]")
    return {name: spec_from_table(where, name, table, source) for name, table in data.items()}


def load_catalogue() -> dict[str, ObjectSpec]:
    """The package's catalogue, by name."""
    text = resources.files("stiffgrip.sim").joinpath(CATALOGUE_RESOURCE).read_text("utf-8")
    return catalogue_from_text(text, f"the object catalogue ({CATALOGUE_RESOURCE})")


def load_object_file(path: Path) -> ObjectSpec:
    """The one object of a user's file (the catalogue's form, one table)."""
    data = read_toml(path, ObjectCatalogueError, "the object file")
    if len(data) != 1:
        raise ObjectCatalogueError(
            f"{path}: holds {len(data)} tables ({', '.join(data) or 'none'}); write exactly "
            "one object table, e.g. [mine] with law = \"polynomial\", law_n_per_cm = [...]")
    (name, table), = data.items()
    return spec_from_table(str(path), name, table, source=str(path))


def load_object_choice(choice: str | None) -> ObjectSpec:
    """`--object NAME|FILE`: a catalogue name, or the path of a user's file (None: the
    default, the sponge)."""
    catalogue = load_catalogue()
    choice = DEFAULT_OBJECT if choice is None else choice
    if choice in catalogue:
        return catalogue[choice]
    path = Path(choice)
    if path.suffix == ".toml" or path.exists():
        return load_object_file(path)
    raise ObjectCatalogueError(f"object {choice!r}: give one of {', '.join(catalogue)} or "
                               "the path of a .toml object file (host/docs/objects.md)")
