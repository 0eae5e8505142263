"""Reading TOML: the one place that bridges Python 3.10 (tomli) and 3.11+ (tomllib), and the one
way a config loader turns a missing or malformed file into its own clear error."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on 3.10
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError
loads = tomllib.loads


def read_toml(path: Path, error_type: type[Exception], what: str) -> dict[str, Any]:
    """Parse the file at `path`; failures raise `error_type` naming `what` and the path."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise error_type(f"cannot read {what} {path}: {error.strerror}") from None
    try:
        return loads(text)
    except TOMLDecodeError as error:
        raise error_type(f"{path} is not valid TOML: {error}") from None
