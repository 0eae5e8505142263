"""Reading input files: the one place that bridges Python 3.10 (tomli) and 3.11+ (tomllib), and
the one way a loader of a TOML or JSON file turns a missing, binary or malformed one into its own
clear error, naming the file."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on 3.10
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError
loads = tomllib.loads


def read_text_file(path: Path, error_type: type[Exception], what: str) -> str:
    """The UTF-8 text of the file at `path`; a missing, unreadable or binary file raises
    `error_type` naming `what` and the path (never a bare UnicodeDecodeError)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except IsADirectoryError:
        raise error_type(f"{what} {path} is a folder; give the file") from None
    except OSError as error:
        raise error_type(f"cannot read {what} {path}: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise error_type(f"{what} {path} is not a text file (byte {error.start} is not UTF-8); "
                         "give the file this asks for") from None


def read_toml(path: Path, error_type: type[Exception], what: str) -> dict[str, Any]:
    """Parse the file at `path`; failures raise `error_type` naming `what` and the path."""
    text = read_text_file(path, error_type, what)
    try:
        return loads(text)
    except TOMLDecodeError as error:
        raise error_type(f"{path} is not valid TOML: {error}") from None


def read_json_object(path: Path, error_type: type[Exception], what: str) -> dict[str, Any]:
    """Parse the JSON object in the file at `path`; failures (not JSON, not an object, NaN
    or infinities, which JSON has no words for) raise `error_type` naming `what` and the
    path."""
    def refuse(constant: str) -> float:
        raise ValueError(f"{constant} is not a number JSON allows")
    text = read_text_file(path, error_type, what)
    try:
        data = json.loads(text, parse_constant=refuse)
    except ValueError as error:  # json.JSONDecodeError is one
        raise error_type(f"{what} {path} is not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise error_type(f"{what} {path} holds a JSON {type(data).__name__}, not an object; "
                         "give the file this asks for")
    return data
