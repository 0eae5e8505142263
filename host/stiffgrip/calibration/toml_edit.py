"""Setting and removing keys of a person's TOML file in place, keeping every other line.

A calibration writes its results into files people also edit (the rig config, the bus file),
and their comments and layout must survive that. tomllib only reads and tomli_w writes whole
documents without comments, so this edits lines: the table's header is found (or the table
appended), a key's line (with any continuation lines of a multi-line value) replaced, removed
or inserted at the end of the table, and every other byte kept. A key line keeps its trailing
comment unless the edit gives a new one.

The edit is checked before anything is written: the new text must parse, and parse to the
old document with exactly the edits applied (so a file this cannot edit safely, e.g. a table
given as an inline table or by dotted keys, is refused, not damaged). The caller's `validate`
then sees the new document, and the file is replaced atomically.

    edit_toml_file(path, {"gripper": {"k_g_n_per_cm": 52.1},
                          "cameras.front": {"jaw_axis": [0.998, 0.052]},
                          ("servo", 2): {"offset_deg": -7.5}},        # the third [[servo]]
                   comments={"gripper": {"k_g_n_per_cm": "calibrate gripper"}})

A value of None removes the key.
"""

from __future__ import annotations

import copy
import os
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import tomli_w

from ..toml_files import TOMLDecodeError, loads, read_text_file

TableAddress = str | tuple[str, int]  # "a.b" for [a.b]; ("servo", i) for the i-th [[servo]]
Edits = Mapping[TableAddress, Mapping[str, Any]]

_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\"' -]+?)\s*(\]\]?)\s*(#.*)?$")


class TomlEditError(ValueError):
    """The file cannot be edited in place; the message says why and what to do."""


def _table_name(raw: str) -> str:
    return ".".join(part.strip().strip("\"'") for part in raw.split("."))


def _headers(lines: list[str]) -> list[tuple[int, str, bool]]:
    """(line index, table name, is an array-of-tables header) of every header line."""
    found = []
    for index, line in enumerate(lines):
        match = _HEADER.match(line)
        if match and len(match.group(1)) == len(match.group(3)):
            found.append((index, _table_name(match.group(2)), match.group(1) == "[["))
    return found


def toml_value(value: Any) -> str:
    """`value` as TOML text; a flat array on one line (tomli_w puts each item on its own)."""
    if isinstance(value, list | tuple) and not any(isinstance(v, list | tuple | dict)
                                                    for v in value):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[len("v = "):].rstrip("\n")


def _key_span(lines: list[str], start: int, key: str) -> tuple[int, str]:
    """How many lines the key's assignment at `start` takes, and its trailing comment."""
    for end in range(start + 1, len(lines) + 1):
        chunk = "".join(lines[start:end])
        try:
            loads(chunk)
        except TOMLDecodeError:
            continue
        last = lines[end - 1].rstrip("\n")
        head = "".join(lines[start:end - 1])
        for position in (i for i, char in enumerate(last) if char == "#"):
            try:
                if key in loads(head + last[:position]):
                    return end - start, last[position:]
            except TOMLDecodeError:
                continue
        return end - start, ""
    return 1, ""


def _key_pattern(key: str) -> re.Pattern[str]:
    return re.compile(rf"^\s*(?:{re.escape(key)}|\"{re.escape(key)}\"|'{re.escape(key)}')\s*=")


def _table_range(lines: list[str], address: TableAddress) -> tuple[int, int] | None:
    """The lines of the table's body (after its header, up to the next header)."""
    headers = _headers(lines)
    name, index = (address, None) if isinstance(address, str) else address
    matches = [h for h in headers if h[1] == name and h[2] == (index is not None)]
    if index is not None:
        matches = matches[index:index + 1]
    if not matches:
        return None
    start = matches[0][0]
    end = next((h[0] for h in headers if h[0] > start), len(lines))
    return start + 1, end


def _new_table(lines: list[str], name: str) -> tuple[int, int]:
    """Add the header [name]: before its first sub-table if it has some, else at the end."""
    headers = _headers(lines)
    at = next((h[0] for h in headers if h[1].startswith(name + ".")), None)
    if at is None:
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        if any(line.strip() for line in lines):
            lines.append("\n")
        lines.append(f"[{name}]\n")
        return len(lines), len(lines)
    lines[at:at] = [f"[{name}]\n", "\n"]
    return at + 1, at + 1


def _edit_table(lines: list[str], address: TableAddress, changes: Mapping[str, Any],
                comments: Mapping[str, str]) -> None:
    span = _table_range(lines, address)
    if span is None:
        if not isinstance(address, str):
            raise TomlEditError(f"there is no [[{address[0]}]] number {address[1] + 1}")
        if all(value is None for value in changes.values()):
            return
        span = _new_table(lines, address)
    start, end = span
    for key, value in changes.items():
        at = next((i for i in range(start, end) if _key_pattern(key).match(lines[i])), None)
        note = comments.get(key)
        if at is not None:
            count, old_comment = _key_span(lines, at, key)
            if value is None:
                replacement = []
            else:
                comment = f"  # {note}" if note else (f"  {old_comment}" if old_comment else "")
                replacement = [f"{key} = {toml_value(value)}{comment}\n"]
            lines[at:at + count] = replacement
            end += len(replacement) - count
        elif value is not None:
            body = [i for i in range(start, end)
                    if lines[i].strip() and not lines[i].lstrip().startswith("#")]
            insert = body[-1] + 1 if body else start
            if insert > 0 and not lines[insert - 1].endswith("\n"):
                lines[insert - 1] += "\n"
            comment = f"  # {note}" if note else ""
            lines.insert(insert, f"{key} = {toml_value(value)}{comment}\n")
            end += 1


def _expected(data: dict[str, Any], edits: Edits) -> dict[str, Any]:
    """The document with the edits applied, to check the edited text against."""
    expected = copy.deepcopy(data)
    for address, changes in edits.items():
        if isinstance(address, str):
            table = expected
            for part in address.split("."):
                table = table.setdefault(part, {})
        else:
            table = expected[address[0]][address[1]]
        for key, value in changes.items():
            if value is None:
                table.pop(key, None)
            else:
                table[key] = [*value] if isinstance(value, tuple) else value
    return expected


def _same(a: Any, b: Any) -> bool:
    """Equal documents, with numbers compared at the precision they were written."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, int | float) and isinstance(b, int | float) and \
            abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))
    return a == b


def edit_toml_text(text: str, edits: Edits,
                   comments: Mapping[TableAddress, Mapping[str, str]] | None = None,
                   ) -> tuple[str, dict[str, Any]]:
    """The edited text and the document it parses to (see the module docstring)."""
    try:
        data = loads(text)
    except TOMLDecodeError as error:
        raise TomlEditError(f"it is not valid TOML ({error}); fix it first") from None
    lines = text.splitlines(keepends=True)
    for address, changes in edits.items():
        _edit_table(lines, address, changes, (comments or {}).get(address, {}))
    updated = "".join(lines)
    try:
        parsed = loads(updated)
    except TOMLDecodeError as error:
        parsed = None
        problem = str(error)
    if parsed is None or not _same(parsed, _expected(data, edits)):
        where = ", ".join(f"[{a}]" if isinstance(a, str) else f"[[{a[0]}]]" for a in edits)
        detail = f" ({problem})" if parsed is None else ""
        raise TomlEditError(f"its tables {where} are not laid out one key per line under "
                            f"their own [header]{detail}; write them that way, or make the "
                            "change by hand")
    return updated, parsed


def edit_toml_file(path: str | Path, edits: Edits, *,
                   comments: Mapping[TableAddress, Mapping[str, str]] | None = None,
                   validate: Callable[[dict[str, Any]], object] | None = None,
                   create: bool = False) -> dict[str, Any]:
    """Apply `edits` to the TOML file at path in place and return the new document.

    validate(document) may raise to refuse the result (the file is then left alone);
    create: a missing file starts empty (else TomlEditError). The file is replaced
    atomically, through a temporary file beside it."""
    path = Path(path)
    if path.exists():
        text = read_text_file(path, TomlEditError, "the file")
    elif create:
        text = ""
    else:
        raise TomlEditError(f"{path} does not exist")
    try:
        updated, document = edit_toml_text(text, edits, comments)
    except TomlEditError as error:
        raise TomlEditError(f"cannot edit {path}: {error}") from None
    if validate is not None:
        validate(document)
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_text(updated, encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        raise TomlEditError(f"cannot write {path}: {error.strerror or error}") from None
    return document
