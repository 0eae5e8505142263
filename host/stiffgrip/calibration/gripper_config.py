"""Writing the calibrated k_g into an estimation (rig) config TOML.

`estimation/config.py` reads the gripper's stiffness from `[gripper] k_g_n_per_cm` (N/cm,
the only place cm appears). `write_k_g` creates the file, or updates that one key in place:
the `[gripper]` table is found (or appended), its `k_g_n_per_cm` line replaced (or inserted
right after the header), and every other line, comment and table is kept byte for byte.
tomllib only reads, so this is a line edit, checked by parsing the result with
`config_from_dict` before the file is replaced (atomically, via a temporary file).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..estimation.config import ConfigError, EstimationConfig, config_from_dict
from ..toml_files import read_text_file, tomllib

SECTION = "gripper"
KEY = "k_g_n_per_cm"
_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\"' -]+?)\s*\]\s*(#.*)?$")
_KEY_LINE = re.compile(rf"^\s*{KEY}\s*=")


def _updated_text(text: str, line: str) -> str:
    lines = text.splitlines(keepends=True)
    start = next((i for i, raw in enumerate(lines)
                  if (m := _HEADER.match(raw)) and m.group(1).strip("\"'") == SECTION), None)
    if start is None:
        prefix = "" if not text or text.endswith("\n") else "\n"
        gap = "\n" if text.strip() else ""
        return f"{text}{prefix}{gap}[{SECTION}]\n{line}\n"
    end = next((i for i in range(start + 1, len(lines)) if _HEADER.match(lines[i])
                or lines[i].lstrip().startswith("[[")), len(lines))
    for i in range(start + 1, end):
        if _KEY_LINE.match(lines[i]):
            lines[i] = line + "\n"
            return "".join(lines)
    lines.insert(start + 1, line + "\n")
    return "".join(lines)


def write_k_g(path: str | Path, k_g_n_per_m: float, note: str = "") -> EstimationConfig:
    """Set `[gripper] k_g_n_per_cm` in the TOML at `path` (created if missing) from k_g in
    N/m; `note` becomes the line's comment. Returns the config as `load_config` now reads it.
    Raises ConfigError when the existing file is unreadable or invalid (it is left alone)."""
    path = Path(path)
    if not k_g_n_per_m > 0:
        raise ConfigError(f"k_g = {k_g_n_per_m} N/m: must be positive")
    text = read_text_file(path, ConfigError, "the config") if path.exists() else ""
    try:
        config_from_dict(tomllib.loads(text))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path} is not valid TOML ({error}); fix it before calibrating") \
            from None
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}; fix it before calibrating") from None
    comment = f"  # {note}" if note else ""
    line = f"{KEY} = {k_g_n_per_m / 100.0:.6g}{comment}"
    updated = _updated_text(text, line)
    config = config_from_dict(tomllib.loads(updated))  # the edit must parse and validate
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_text(updated, encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        raise ConfigError(f"cannot write {path}: {error.strerror}") from None
    return config
