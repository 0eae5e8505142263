"""Writing the calibrated k_g into an estimation config TOML.

`estimation/config.py` reads the gripper's stiffness from `[gripper] k_g_n_per_cm` (N/cm,
the only place cm appears). `write_k_g` creates the file, or updates that one key in place
(`toml_edit`: every other line, comment and table is kept byte for byte), checked by parsing
the result with `config_from_dict` before the file is replaced. (A rig config's own
`[gripper]` and `[cameras.front]` are written by `cli/calibrate_gripper.py` with `toml_edit`
too, checked by the rig config's loader.)
"""

from __future__ import annotations

from pathlib import Path

from ..estimation.config import ConfigError, EstimationConfig, config_from_dict
from ..toml_files import read_text_file, tomllib
from .toml_edit import TomlEditError, edit_toml_file

SECTION = "gripper"
KEY = "k_g_n_per_cm"


def k_g_n_per_cm(k_g_n_per_m: float) -> float:
    """k_g (N/m) as the file writes it: N/cm to 6 significant digits."""
    return float(f"{k_g_n_per_m / 100.0:.6g}")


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
    try:
        document = edit_toml_file(path, {SECTION: {KEY: k_g_n_per_cm(k_g_n_per_m)}},
                                  comments={SECTION: {KEY: note}} if note else None,
                                  validate=config_from_dict, create=True)
    except TomlEditError as error:
        raise ConfigError(str(error)) from None
    return config_from_dict(document)
