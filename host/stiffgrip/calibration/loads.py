"""The known loads of a calibration: read from a CSV or TOML file, in grams or newtons.

CSV: a header naming the unit column, `grams` or `newtons`, then one load per line; an
optional `label` column names each weight; `#` starts a comment.

    # the brass set, stacked on the jaw's pan
    grams,label
    200,A
    500,B

TOML: `unit = "g"` or `unit = "N"`, and `loads = [...]`.

    unit = "g"
    loads = [200, 500, 1000, 2000]

A zero load is the tare and may be listed (it is measured anyway). Loads must be finite,
non-negative and distinct; they are used in ascending order.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..toml_files import tomllib
from .errors import PointsFileError
from .units import grams_to_newtons

UNITS = {"g": "g", "grams": "g", "gram": "g", "n": "N", "newtons": "N", "newton": "N"}


@dataclass(frozen=True)
class KnownLoad:
    """One reference load: `force_n` in newtons, `text` as the technician knows it ("500 g")."""

    force_n: float
    text: str


@dataclass(frozen=True)
class LoadPlan:
    """Known loads, ascending, zero excluded (the tare is always measured)."""

    loads: tuple[KnownLoad, ...]
    source: str = "(given)"

    @property
    def full_scale_n(self) -> float:
        """The heaviest load, newtons: the full scale the statistics are relative to."""
        return self.loads[-1].force_n

    def forces_n(self) -> list[float]:
        return [load.force_n for load in self.loads]

    def require(self, count: int, why: str) -> None:
        if len(self.loads) < count:
            raise PointsFileError(
                f"{self.source}: {len(self.loads)} non-zero load(s), but {why} needs at least "
                f"{count}; add known loads spanning the range of use"
            )


def plan_from_values(
    values: Iterable[float], unit: str, source: str = "(given)", labels: Iterable[str] = ()
) -> LoadPlan:
    """A LoadPlan from numbers in `unit` ("g" or "N"); refuses negative, non-finite or
    repeated loads with a PointsFileError."""
    unit_key = UNITS.get(unit.strip().lower())
    if unit_key is None:
        raise PointsFileError(f"{source}: unknown unit {unit!r}; use g or N")
    label_list = list(labels)
    seen: dict[float, str] = {}
    loads: list[KnownLoad] = []
    for index, value in enumerate(values):
        text = f"{value:g} {unit_key}"
        if index < len(label_list) and label_list[index]:
            text += f" ({label_list[index]})"
        if not math.isfinite(value) or value < 0:
            raise PointsFileError(f"{source}: load {value!r} is not a finite, non-negative number")
        if value in seen:
            raise PointsFileError(
                f"{source}: the load {value:g} {unit_key} is listed twice; list each weight once"
            )
        seen[value] = text
        if value == 0:
            continue
        force_n = grams_to_newtons(value) if unit_key == "g" else float(value)
        loads.append(KnownLoad(force_n, text))
    loads.sort(key=lambda load: load.force_n)
    if not loads:
        raise PointsFileError(f"{source}: no non-zero loads")
    return LoadPlan(tuple(loads), source)


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise PointsFileError(f"{where}: {text!r} is not a number") from None


def _read_csv(text: str, source: str) -> LoadPlan:
    lines = [
        line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise PointsFileError(f"{source}: empty; expected a header (grams or newtons) and loads")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [cell.strip().lower() for cell in rows[0]]
    unit_columns = [i for i, name in enumerate(header) if name in UNITS]
    if len(unit_columns) != 1:
        raise PointsFileError(
            f"{source}: the header {rows[0]!r} must name exactly one load column, "
            "`grams` or `newtons` (see host/docs/calibration.md)"
        )
    column = unit_columns[0]
    label_column = header.index("label") if "label" in header else None
    values, labels = [], []
    for line_number, row in enumerate(rows[1:], start=2):
        if column >= len(row) or not row[column].strip():
            raise PointsFileError(f"{source}, data line {line_number}: no load in {row!r}")
        values.append(_number(row[column].strip(), f"{source}, data line {line_number}"))
        has_label = label_column is not None and label_column < len(row)
        labels.append(row[label_column].strip() if has_label else "")
    return plan_from_values(values, header[column], source, labels)


def _read_toml(text: str, source: str) -> LoadPlan:
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise PointsFileError(f"{source}: not valid TOML ({error})") from None
    unknown = sorted(set(document) - {"unit", "loads"})
    if unknown:
        raise PointsFileError(f"{source}: unknown key {unknown[0]!r}; a points TOML holds only "
                              'unit = "g" or "N" and loads = [...] (see '
                              "host/docs/calibration.md)")
    unit, loads = document.get("unit"), document.get("loads")
    if not isinstance(unit, str) or not isinstance(loads, list):
        raise PointsFileError(
            f'{source}: expected unit = "g" or "N" and loads = [...] (see host/docs/calibration.md)'
        )
    values = []
    for value in loads:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise PointsFileError(f"{source}: load {value!r} is not a number")
        values.append(float(value))
    return plan_from_values(values, unit, source)


def read_points(path: str | Path) -> LoadPlan:
    """Read a known-loads file (.csv or .toml; see the module docstring)."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PointsFileError(f"{source}: no such points file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise PointsFileError(f"{source}: cannot read it ({error})") from None
    if path.suffix.lower() == ".toml":
        return _read_toml(text, source)
    return _read_csv(text, source)
