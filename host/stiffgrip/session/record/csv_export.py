"""A session log (`session.record.session_log`) as CSV files, one per topic (`stiffgrip export`).

    export_csv(read_session_log("session.mcap"), "csv")
"""

from __future__ import annotations

import base64
import csv
from pathlib import Path
from typing import Any

from .log_reader import SessionLogContents
from .session_log import IMAGE_SCHEMA


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """A JSON value as flat columns: nested keys joined with ".", list items by index
    ("joint_rad.0"); an empty object or list is one empty cell."""
    if isinstance(data, dict) and data:
        columns: dict[str, Any] = {}
        for key, value in data.items():
            columns.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
        return columns
    if isinstance(data, list) and data:
        columns = {}
        for index, value in enumerate(data):
            columns.update(flatten(value, f"{prefix}.{index}" if prefix else str(index)))
        return columns
    if isinstance(data, dict | list):
        return {prefix: ""}
    return {prefix: data}


def csv_name(topic: str) -> str:
    """The file stem for a topic: "/camera/front/detection" -> "camera_front_detection"."""
    stem = "_".join(part for part in topic.split("/") if part)
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in stem) or "root"


def export_csv(contents: SessionLogContents, out_dir: str | Path) -> dict[str, Path]:
    """One CSV per topic in out_dir (created): log_time_ns, then the payload's flattened
    fields (the union over the topic's messages, in first-seen order). Image topics
    (foxglove.CompressedImage) are written as one file per frame in a folder named like the
    topic, and their CSV lists the files instead of the base64 data. Returns topic -> CSV.
    Raises OSError when out_dir cannot be written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for topic, messages in contents.messages.items():
        stem = csv_name(topic)
        image = contents.schema_names.get(topic) == IMAGE_SCHEMA[0]
        rows = []
        for index, message in enumerate(messages):
            data = dict(message.data)
            if image and isinstance(data.get("data"), str):
                folder = out / stem
                folder.mkdir(exist_ok=True)
                name = f"{index:06d}.{data.get('format') or 'bin'}"
                (folder / name).write_bytes(base64.b64decode(data.pop("data")))
                data["file"] = f"{stem}/{name}"
            rows.append({"log_time_ns": message.log_time_ns, **flatten(data)})
        columns = list(dict.fromkeys(key for row in rows for key in row))
        # A field that is null in some messages and a list or object in others (the fit's
        # coefficients before it is ready): its items' columns say it all, blank when null.
        parents = {column for column in columns
                   if any(other.startswith(column + ".") for other in columns)
                   and all(row.get(column) in (None, "") for row in rows)}
        columns = [column for column in columns if column not in parents]
        path = out / f"{stem}.csv"
        with path.open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=columns, restval="", extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
        written[topic] = path
    return written
