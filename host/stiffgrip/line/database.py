"""results.sqlite: one row per part of the line (stdlib sqlite3; host/docs/line.md has the
schema).

    parts   one row per part: its truth, each feature (value and sigma; NULL when not
            measured), the on-line verdict and where its run folder is
    line    one row: how the line was run (seed, objects, object, reference)
"""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..inspection.features import FEATURES
from .parts import PartResult

PARTS_COLUMNS: tuple[tuple[str, str], ...] = (
    ("part_index", "INTEGER PRIMARY KEY"),
    ("object", "TEXT NOT NULL"),
    ("scale", "REAL NOT NULL"),
    ("size_offset_m", "REAL NOT NULL"),
    ("defect", "TEXT"),
    ("defect_fraction", "REAL"),
    ("stiffness_factor", "REAL NOT NULL"),
    ("force_noise_n", "REAL NOT NULL"),
    ("rig_seed", "INTEGER NOT NULL"),
    ("learned_from", "INTEGER NOT NULL"),
    *((column, "REAL") for name in FEATURES for column in (name, f"{name}_sigma")),
    ("verdict", "TEXT"),
    ("certain", "INTEGER"),
    ("contact_to_verdict_s", "REAL"),
    ("verdict_compression_m", "REAL"),
    ("reasons", "TEXT"),
    ("stop_reason", "TEXT NOT NULL"),
    ("simulated_time_s", "REAL NOT NULL"),
    ("wall_time_s", "REAL NOT NULL"),
    ("run_folder", "TEXT NOT NULL"),
)
LINE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("seed", "INTEGER NOT NULL"), ("objects", "INTEGER NOT NULL"), ("object", "TEXT NOT NULL"),
    ("reference", "TEXT NOT NULL"), ("learned", "INTEGER NOT NULL"),
    ("false_reject_risk", "REAL NOT NULL"), ("compression_m", "REAL NOT NULL"),
)


def part_row(result: PartResult, learned_from: bool) -> dict[str, Any]:
    """The parts table's row for one result (columns as `PARTS_COLUMNS`)."""
    part, verdict = result.part, result.inspection or {}
    row: dict[str, Any] = {
        "part_index": part.index, "object": part.object.name, "scale": part.scale,
        "size_offset_m": part.size_offset_m, "defect": part.defect,
        "defect_fraction": part.object.defect_fraction if part.defect else None,
        "stiffness_factor": part.object.stiffness_factor,
        "force_noise_n": part.force_noise_n, "rig_seed": part.rig_seed,
        "learned_from": int(learned_from)}
    for name in FEATURES:
        measured = result.feature(name)
        row[name], row[f"{name}_sigma"] = measured.value, measured.sigma
    certain = verdict.get("certain")
    row.update({
        "verdict": verdict.get("verdict"),
        "certain": None if certain is None else int(certain),
        "contact_to_verdict_s": verdict.get("contact_to_verdict_s"),
        "verdict_compression_m": verdict.get("compression_m"),
        "reasons": "; ".join(verdict.get("reasons", [])) or None,
        "stop_reason": result.stop_reason, "simulated_time_s": result.simulated_time_s,
        "wall_time_s": result.wall_time_s, "run_folder": result.name})
    return row


def _create(connection: sqlite3.Connection, table: str,
            columns: Sequence[tuple[str, str]]) -> None:
    connection.execute(f"CREATE TABLE {table} ("
                       + ", ".join(f"{name} {kind}" for name, kind in columns) + ")")


def _insert(connection: sqlite3.Connection, table: str, columns: Sequence[tuple[str, str]],
            rows: Sequence[dict[str, Any]]) -> None:
    names = [name for name, _ in columns]
    connection.executemany(
        f"INSERT INTO {table} ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})",
        [tuple(row[name] for name in names) for row in rows])


def write_database(path: Path, rows: Sequence[dict[str, Any]], line: dict[str, Any]) -> None:
    """A new results.sqlite at path (which must not exist) with the parts' rows and the
    line's row."""
    connection = sqlite3.connect(path)
    try:
        with connection:
            _create(connection, "parts", PARTS_COLUMNS)
            _create(connection, "line", LINE_COLUMNS)
            _insert(connection, "parts", PARTS_COLUMNS, rows)
            _insert(connection, "line", LINE_COLUMNS, [line])
    finally:
        connection.close()


def read_parts(path: Path) -> list[dict[str, Any]]:
    """The parts table's rows, by part index."""
    connection = sqlite3.connect(path)
    connection.row_factory = sqlite3.Row
    try:
        return [dict(row) for row in connection.execute(
            "SELECT * FROM parts ORDER BY part_index")]
    finally:
        connection.close()

