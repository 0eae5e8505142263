"""Every repository path the README and the docs name exists: a reader who follows one finds
the file (a rename that forgets the docs fails here)."""

from __future__ import annotations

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
