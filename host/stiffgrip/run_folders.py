"""The run-folder policy: how every command that writes a folder of results treats its
`--out` (host/docs/cli.md, "Run folders"). Nothing an earlier run wrote is ever replaced in
part or mixed with a new run's files.

    staged = StagedFolder("runs/a")          # checks runs/a now, before any work
    ... write into staged.path ...
    staged.commit()                          # runs/a is the new run, whole
    # or staged.abort("SIGINT before the grasp began"), or staged.discard()

- A run is written into a staging folder beside its `--out`, `<name>.partial-<random>`, and
  renamed into place when it ends: a folder under the asked-for name always holds one whole
  run, and a run killed outright (kill -9, power loss) leaves its partial folder, named so.
- An `--out` that holds anything is refused, before any work starts, unless `overwrite`:
  then the earlier folder is replaced whole when the new run ends, never merged.
- Protected folders (replay's source run) are refused, with their parents and children.
- An aborted run (stopped before it had a result) is marked: `ABORTED.txt` says why. It
  takes `--out` only if `--out` was free; otherwise it goes beside it as
  `<name>.aborted-<time>` and the earlier run stays untouched.
- A command whose result is one file (`calibrate camera --out left.json`) follows the same
  rules for it: `check_out_file` before any work, `write_file_whole` at the end.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import time
from collections.abc import Callable, Iterable
from pathlib import Path

ABORTED_MARK = "ABORTED.txt"


class RunFolderError(ValueError):
    """The output folder cannot be used; the message says why and what to do."""


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_out_folder(out: str | Path, *, overwrite: bool = False,
                     protect: Iterable[str | Path] = (), option: str = "--out") -> Path:
    """The folder `out`, checked for a new run (see the module docstring); RunFolderError
    naming `option` if it cannot take one."""
    final = Path(out)
    if final.exists() and not final.is_dir():
        raise RunFolderError(f"{option} {final} is a file; give a folder for the run")
    resolved = final.resolve()
    for source in protect:
        source_dir = Path(source).resolve()
        if _inside(resolved, source_dir) or _inside(source_dir, resolved):
            raise RunFolderError(f"{option} {final} would write over or into the folder of "
                                 f"its input ({source}); give a folder of its own")
    if final.is_dir() and any(final.iterdir()) and not overwrite:
        raise RunFolderError(f"{option} {final} already holds files (an earlier run?); give "
                             "a new folder, or --overwrite to replace it whole")
    _check_creatable(final, resolved, option)
    return final


def _check_creatable(given: Path, resolved: Path, option: str) -> None:
    """RunFolderError unless the nearest existing folder on the way to `resolved` is one we
    may write in."""
    existing = resolved
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise RunFolderError(f"cannot create {option} {given}: {existing} is not a writable "
                             "folder; choose another place")


def fresh_folder(parent: str | Path, stem: str) -> Path:
    """parent/stem, or parent/stem-2, -3 ... : the first name not yet taken (for a default
    `--out` made from the time, when two runs start in the same second)."""
    candidate, number = Path(parent) / stem, 1
    while candidate.exists():
        number += 1
        candidate = Path(parent) / f"{stem}-{number}"
    return candidate


def _new_folder(parent: Path, prefix: str) -> Path:
    """A new folder parent/prefix<random> (tempfile.mkdtemp would make it private, 0700:
    this one gets the user's usual permissions)."""
    while True:
        path = parent / f"{prefix}{secrets.token_hex(4)}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path


class StagedFolder:
    """A run on its way to `final` (checked as `check_out_folder` does): write into `path`,
    then `commit`, `abort` or `discard` once. `location` is where the run is now."""

    def __init__(self, final: str | Path, *, overwrite: bool = False,
                 protect: Iterable[str | Path] = (), option: str = "--out") -> None:
        self.final = check_out_folder(final, overwrite=overwrite, protect=protect,
                                      option=option)
        self.overwrite, self.option = overwrite, option
        try:
            self.final.parent.mkdir(parents=True, exist_ok=True)
            self.path = _new_folder(self.final.parent, f"{self.final.name}.partial-")
        except OSError as error:
            raise RunFolderError(f"cannot create {option} {self.final}: "
                                 f"{error.strerror or error}; choose another place") from None
        self.location = self.path
        self._done = False

    def commit(self) -> Path:
        """Put the run in place under `final` (replacing an earlier folder whole, if
        overwrite allowed it); returns `final`. RunFolderError, the run left in its partial
        folder, if `final` filled up meanwhile without overwrite."""
        self._finish()
        final = self.final
        if final.exists() and any(final.iterdir()) and not self.overwrite:
            raise RunFolderError(f"{self.option} {final} was filled by something else while "
                                 f"this run wrote; the run is in {self.path}")
        if final.exists():
            # Renamed aside first: a folder cannot be renamed over a non-empty one, and the
            # earlier run is deleted only once the new one is in place.
            replaced = _new_folder(final.parent, f"{final.name}.replaced-")
            os.rename(final, replaced / final.name)
            os.rename(self.path, final)
            shutil.rmtree(replaced, ignore_errors=True)
        else:
            os.rename(self.path, final)
        self.location = final
        return final

    def abort(self, reason: str) -> Path:
        """Keep the run, marked aborted (why: reason): under `final` if that is free, else
        beside it; returns where it is. Never touches an earlier run."""
        self._finish()
        (self.path / ABORTED_MARK).write_text(f"aborted: {reason}\n", encoding="utf-8")
        final = self.final
        with contextlib.suppress(OSError):
            final.rmdir()  # an empty folder holds no earlier run
        target = final
        if final.exists():
            stamp = time.strftime("%Y%m%d-%H%M%S")
            target = fresh_folder(final.parent, f"{final.name}.aborted-{stamp}")
        os.rename(self.path, target)
        self.location = target
        return target

    def discard(self) -> None:
        """Drop the run: nothing of it is worth keeping (bad input found on the way)."""
        self._finish()
        shutil.rmtree(self.path, ignore_errors=True)

    @property
    def done(self) -> bool:
        """Committed, aborted or discarded."""
        return self._done

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Leaving the block with the run neither committed nor aborted drops it."""
        if not self._done:
            self.discard()

    def _finish(self) -> None:
        if self._done:
            raise RuntimeError("this run folder was already committed, aborted or discarded")
        self._done = True


def check_out_file(out: str | Path, *, overwrite: bool = False, option: str = "--out") -> Path:
    """The file `out`, checked for a new result before any work: RunFolderError if it is a
    folder, exists (unless overwrite) or cannot be created."""
    path = Path(out)
    if path.is_dir():
        raise RunFolderError(f"{option} {path} is a folder; give a file name")
    if path.exists() and not overwrite:
        raise RunFolderError(f"{option} {path} exists (an earlier result?); give a new name, "
                             "or --overwrite to replace it")
    _check_creatable(path, path.resolve().parent, option)
    return path


def write_file_whole(out: str | Path, save: Callable[[Path], object]) -> Path:
    """Call `save(path)` on a partial file beside `out`, then rename it to `out`: the name
    never holds half a file, and an earlier one is replaced only by a whole new one."""
    final = Path(out)
    final.parent.mkdir(parents=True, exist_ok=True)
    partial = final.with_name(f"{final.name}.partial-{secrets.token_hex(4)}{final.suffix}")
    try:
        save(partial)
        os.replace(partial, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            partial.unlink()
    return final
