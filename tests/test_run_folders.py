"""The run-folder policy (`stiffgrip.run_folders`) and the commands that follow it: nothing an
earlier run wrote is replaced in part, mixed with a new run's files, or written over by a
replay of it."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from stiffgrip.cli.main import main
from stiffgrip.run_folders import (
    ABORTED_MARK,
    RunFolderError,
    StagedFolder,
    check_out_file,
    check_out_folder,
    fresh_folder,
    write_file_whole,
)
from stiffgrip.session.fast_session import FastSession, run_fast_session


def _fingerprint(folder: Path) -> dict[str, str]:
    """Every file under folder, by relative path, with its content's hash."""
    return {str(path.relative_to(folder)): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FastSession]:
    """`stiffgrip session --fast --out good`: an earlier run to protect."""
    out = tmp_path_factory.mktemp("runs") / "good"
    return out, run_fast_session(0, out_dir=out)


def test_a_fresh_or_empty_folder_is_taken_and_a_file_or_full_one_refused(tmp_path) -> None:
    assert check_out_folder(tmp_path / "new") == tmp_path / "new"
    assert check_out_folder(tmp_path) == tmp_path  # empty
    (tmp_path / "old.csv").write_text("x")
    with pytest.raises(RunFolderError, match=r"already holds files.*--overwrite"):
        check_out_folder(tmp_path)
    assert check_out_folder(tmp_path, overwrite=True) == tmp_path
    with pytest.raises(RunFolderError, match="is a file"):
        check_out_folder(tmp_path / "old.csv")
    with pytest.raises(RunFolderError, match="not a writable folder"):
        check_out_folder(tmp_path / "old.csv" / "run")


def test_a_protected_folder_is_refused_with_its_parents_and_children(tmp_path) -> None:
    source = tmp_path / "runs" / "a"
    source.mkdir(parents=True)
    for out in (source, source / "replay", tmp_path / "runs", tmp_path / "runs" / "a" / ".."):
        with pytest.raises(RunFolderError, match="folder of its input"):
            check_out_folder(out, overwrite=True, protect=[source])
    assert check_out_folder(tmp_path / "runs" / "b", protect=[source])


def test_a_run_appears_under_its_name_only_when_committed(tmp_path) -> None:
    final = tmp_path / "run"
    staged = StagedFolder(final)
    (staged.path / "summary.json").write_text("{}")
    assert not final.exists() and staged.path.name.startswith("run.partial-")
    assert staged.commit() == final and staged.location == final
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert (final / "summary.json").read_text() == "{}"
    with pytest.raises(RuntimeError):
        staged.commit()


def test_overwrite_replaces_the_earlier_folder_whole(tmp_path) -> None:
    final = tmp_path / "e"
    final.mkdir()
    (final / "from_a.csv").write_text("a")
    (final / "shared.csv").write_text("a")
    staged = StagedFolder(final, overwrite=True)
    (staged.path / "shared.csv").write_text("b")
    assert (final / "from_a.csv").exists()  # untouched until the new run ends
    staged.commit()
    assert _fingerprint(final) == {"shared.csv": hashlib.sha256(b"b").hexdigest()}
    assert [p.name for p in tmp_path.iterdir()] == ["e"]  # nothing left aside


def test_an_aborted_run_is_marked_and_never_touches_an_earlier_one(tmp_path) -> None:
    free = tmp_path / "free"
    staged = StagedFolder(free)
    (staged.path / "session.mcap").write_bytes(b"log")
    assert staged.abort("SIGINT") == free
    assert (free / ABORTED_MARK).read_text() == "aborted: SIGINT\n"

    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "summary.json").write_text("earlier")
    before = _fingerprint(earlier)
    staged = StagedFolder(earlier, overwrite=True)
    (staged.path / "session.mcap").write_bytes(b"new")
    kept = staged.abort("a second signal")
    assert _fingerprint(earlier) == before
    assert kept.parent == tmp_path and kept.name.startswith("earlier.aborted-")
    assert (kept / "session.mcap").read_bytes() == b"new" and (kept / ABORTED_MARK).exists()


def test_leaving_the_block_without_an_ending_drops_the_run(tmp_path) -> None:
    with pytest.raises(KeyError), StagedFolder(tmp_path / "run") as staged:
        (staged.path / "half").write_text("x")
        raise KeyError("the rig failed to start")
    assert list(tmp_path.iterdir()) == []


def test_fresh_folder_numbers_a_name_that_is_taken(tmp_path) -> None:
    assert fresh_folder(tmp_path, "x") == tmp_path / "x"
    (tmp_path / "x").mkdir()
    (tmp_path / "x-2").mkdir()
    assert fresh_folder(tmp_path, "x") == tmp_path / "x-3"


def test_a_session_into_an_earlier_run_is_refused_before_it_starts(good, capsys) -> None:
    out, _ = good
    before = _fingerprint(out)
    assert main(["session", "--fast", "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and "already holds files" in message
    assert "--overwrite" in message
    assert _fingerprint(out) == before


def test_a_session_with_overwrite_replaces_the_earlier_run_whole(good, tmp_path) -> None:
    out = tmp_path / "p"
    out.mkdir()
    (out / "stale.txt").write_text("from an earlier run")
    assert main(["session", "--fast", "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in good[0].iterdir())
    assert [p.name for p in tmp_path.iterdir()] == ["p"]


def test_replay_never_writes_into_its_source_folder(good, tmp_path, capsys) -> None:
    out, _ = good
    before = _fingerprint(out)
    log = str(out / "session.mcap")
    for argv in (["--out", str(out)], ["--out", str(out), "--overwrite"],
                 ["--out", str(out / "replay")], ["--out", str(out.parent), "--overwrite"]):
        assert main(["replay", log, *argv]) == 2
        assert "folder of its input" in capsys.readouterr().err
    assert _fingerprint(out) == before
    assert main(["replay", log, "--out", str(tmp_path / "r")]) == 0
    assert main(["replay", log, "--out", str(tmp_path / "r")]) == 2
    assert "already holds files" in capsys.readouterr().err


def test_export_into_a_used_folder_is_refused_and_overwrite_leaves_no_stale_csv(
        good, tmp_path, capsys) -> None:
    log = str(good[0] / "session.mcap")
    out = tmp_path / "e"
    assert main(["export", log, "--csv", str(out)]) == 0
    exported = _fingerprint(out)
    (out / "from_another_log.csv").write_text("stale")
    assert main(["export", log, "--csv", str(out)]) == 2
    assert "already holds files" in capsys.readouterr().err
    assert main(["export", log, "--csv", str(out), "--overwrite"]) == 0
    assert _fingerprint(out) == exported
    assert main(["export", log, "--csv", str(good[0]), "--overwrite"]) == 2
    assert "folder of its input" in capsys.readouterr().err


def test_a_one_file_result_is_checked_first_and_written_whole(tmp_path: Path) -> None:
    earlier = tmp_path / "left.json"
    earlier.write_text("earlier")
    with pytest.raises(RunFolderError, match="exists"):
        check_out_file(earlier)
    assert check_out_file(earlier, overwrite=True) == earlier
    with pytest.raises(RunFolderError, match="is a folder"):
        check_out_file(tmp_path)
    with pytest.raises(RunFolderError, match="not a writable folder"):
        check_out_file(earlier / "x.json")

    def fails_halfway(path: Path) -> None:
        path.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_file_whole(earlier, fails_halfway)
    assert earlier.read_text() == "earlier" and os.listdir(tmp_path) == ["left.json"]
    write_file_whole(earlier, lambda path: path.write_text("new"))
    assert earlier.read_text() == "new" and os.listdir(tmp_path) == ["left.json"]
