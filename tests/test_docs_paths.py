"""Every repository path the README and the docs name exists: a reader who follows one finds
the file (a rename that forgets the docs fails here)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from conftest import REPO_ROOT

TOP_LEVEL = ("host/", "bench/", "tests/", "firmware/", "protocol/", ".ci/", "docs/")
# A path-like word: starts at a top-level folder, made of path characters, and ends before a
# sentence's punctuation; one that goes on into a placeholder (<stamp>, *, {a,b}, ...) is a
# pattern, not a path.
PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(map(re.escape, TOP_LEVEL))
                  + r")[\w./+-]*+)(?![<*{])")


def documents() -> list[Path]:
    return [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "host" / "docs").glob("*.md"))]


def named_paths(text: str) -> set[str]:
    found = {match.group(1).rstrip(".+-") for match in PATH.finditer(text)}
    return {path for path in found if "..." not in path}


def test_the_pattern_finds_paths_and_leaves_placeholders() -> None:
    text = ("see `host/docs/cli.md`, bench/soak.py. and runs/<stamp>/x, tests/test_*.py "
            "or firmware/core/ (the core)")
    assert named_paths(text) == {"host/docs/cli.md", "bench/soak.py", "firmware/core/"}


def test_every_named_path_exists() -> None:
    missing = []
    for document in documents():
        for path in sorted(named_paths(document.read_text(encoding="utf-8"))):
            if not (REPO_ROOT / path).exists():
                missing.append(f"{document.relative_to(REPO_ROOT)}: {path}")
    assert missing == [], "\n".join(missing)


PACKAGES = ("calibration", "cli", "devices", "doctor", "emulators", "estimation", "experiments",
            "inspection", "line", "link", "protocol", "session", "sim", "simrig", "vision")
# A code span naming a module or an attribute of one: `session.rigs.sim_rig`,
# `estimation.recording.replay`, `stiffgrip.gripper_model.MarkerLine` (file names such as
# `session.mcap` are not modules).
DOTTED = re.compile(r"`(?:stiffgrip\.)?((?:" + "|".join(PACKAGES) + r")(?:\.\w+)+)[`(]")
FILE_ENDINGS = {"npz", "mcap", "json", "html", "csv", "toml", "md", "py", "jpg", "png", "log"}


def named_modules(text: str) -> set[str]:
    return {match.group(1) for match in DOTTED.finditer(text)
            if match.group(1).rsplit(".", 1)[-1] not in FILE_ENDINGS}


def resolves(dotted: str) -> bool:
    """stiffgrip.<dotted> is a module, or an attribute (a class, a function, a constant, a
    class's attribute) reached from the longest module prefix."""
    parts = ["stiffgrip", *dotted.split(".")]
    for split in range(len(parts), 1, -1):
        try:
            target: object = importlib.import_module(".".join(parts[:split]))
        except ModuleNotFoundError:
            continue
        for name in parts[split:]:
            if not hasattr(target, name):
                return False
            target = getattr(target, name)
        return True
    return False


def test_the_module_pattern_finds_modules_and_leaves_files() -> None:
    text = "`session.rigs.sim_rig`, `estimation.recording.replay(...)`, `session.mcap`, `x.y`"
    assert named_modules(text) == {"session.rigs.sim_rig", "estimation.recording.replay"}
    assert resolves("session.rigs.sim_rig") and resolves("estimation.recording.replay")
    assert not resolves("session.no_such_module")


def test_every_named_module_exists() -> None:
    missing = []
    for document in documents():
        for dotted in sorted(named_modules(document.read_text(encoding="utf-8"))):
            if not resolves(dotted):
                missing.append(f"{document.relative_to(REPO_ROOT)}: {dotted}")
    assert missing == [], "\n".join(missing)
