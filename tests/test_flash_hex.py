"""`stiffgrip flash --hex FILE`: a prebuilt hex uploaded by avrdude alone, through the bootloader
of the --env's board; a fake avrdude on PATH records the command it was given."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from conftest import require_tools
from stiffgrip.cli.main import main

# A stand-in avrdude: records its arguments, prints what avrdude prints, exits with
# $FAKE_AVRDUDE_STATUS.
FAKE_AVRDUDE = """#!{python}
import json, os, sys
with open(os.environ["FAKE_AVRDUDE_LOG"], "a") as log:
    log.write(json.dumps(sys.argv[1:]) + "\\n")
status = int(os.environ.get("FAKE_AVRDUDE_STATUS", "0"))
if status:
    sys.stderr.write("avrdude OS error: cannot open port /dev/ttyACM0: No such file or directory\\n"
                     "avrdude error: unable to open programmer arduino on port /dev/ttyACM0\\n"
                     "\\navrdude done.  Thank you.\\n\\n")
else:
    sys.stderr.write("Writing | ################################################## | 100% 2s"
                     "\\n\\navrdude: 14526 bytes of flash verified\\n"
                     "\\navrdude done.  Thank you.\\n")
sys.exit(status)
"""
HEX_TEXT = ":100000000C9434000C9446000C9446000C9446006A\n:00000001FF\n"


@pytest.fixture
def fake_avrdude(tmp_path, monkeypatch) -> Path:
    """A fake avrdude alone on PATH; returns the file its calls are logged in, one per line."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    program = bin_dir / "avrdude"
    program.write_text(FAKE_AVRDUDE.format(python=sys.executable))
    program.chmod(0o755)
    log = tmp_path / "calls.jsonl"
    monkeypatch.setenv("PATH", str(bin_dir))
    monkeypatch.setenv("FAKE_AVRDUDE_LOG", str(log))
    monkeypatch.delenv("FAKE_AVRDUDE_STATUS", raising=False)
    return log


@pytest.fixture
def hex_file(tmp_path) -> Path:
    path = tmp_path / "firmware.hex"
    path.write_text(HEX_TEXT)
    return path


def calls(log: Path) -> list[list[str]]:
    return [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []


@pytest.mark.parametrize(("env", "expected"), [
    ("uno", ["-p", "m328p", "-c", "arduino", "-b", "115200"]),
    ("nanoatmega328", ["-p", "m328p", "-c", "arduino", "-b", "57600"]),
    ("megaatmega2560", ["-p", "m2560", "-c", "wiring", "-b", "115200", "-D"]),
])
def test_each_board_gets_its_bootloaders_avrdude_command(fake_avrdude, hex_file, capsys, env,
                                                         expected) -> None:
    status = main(["flash", "--env", env, "--port", "/dev/ttyACM0", "--hex", str(hex_file)])
    assert status == 0
    assert calls(fake_avrdude) == [[*expected, "-P", "/dev/ttyACM0",
                                    "-U", f"flash:w:{hex_file}:i"]]
    out, err = capsys.readouterr()
    assert "bytes of flash verified" in err  # avrdude's own output is shown
    assert out.strip().splitlines()[-1] == f"flashed {hex_file} to the {env} on /dev/ttyACM0"


def test_the_default_board_is_the_uno(fake_avrdude, hex_file) -> None:
    assert main(["flash", "--port", "/dev/ttyUSB3", "--hex", str(hex_file)]) == 0
    assert calls(fake_avrdude)[0][:6] == ["-p", "m328p", "-c", "arduino", "-b", "115200"]
    assert calls(fake_avrdude)[0][6:8] == ["-P", "/dev/ttyUSB3"]


def test_a_failing_avrdude_is_its_last_line(fake_avrdude, hex_file, monkeypatch,
                                            capsys) -> None:
    monkeypatch.setenv("FAKE_AVRDUDE_STATUS", "1")
    status = main(["flash", "--port", "/dev/ttyACM0", "--hex", str(hex_file)])
    assert status == 1
    lines = capsys.readouterr().err.strip().splitlines()
    message = lines[-1]
    assert message.startswith("stiffgrip flash: avrdude failed (exit 1): avrdude error: unable "
                              "to open programmer arduino on port /dev/ttyACM0; ")
    assert "stiffgrip setup find-port" in message and "uno: m328p" in message
    assert "Traceback" not in "\n".join(lines)


def test_no_avrdude_says_how_to_install_it(tmp_path, hex_file, monkeypatch, capsys) -> None:
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert main(["flash", "--port", "/dev/ttyACM0", "--hex", str(hex_file)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "avrdude not found" in err and "apt-get install avrdude" in err


@pytest.mark.parametrize(("make", "complaint"), [
    (lambda folder: folder / "missing.hex", "no such hex file"),
    (lambda folder: folder, "is not a file"),
    (lambda folder: _write(folder / "firmware.elf", b"\x7fELF\x01\x01"), "not an Intel hex file"),
    (lambda folder: _write(folder / "a:b.hex", HEX_TEXT.encode()), "':'"),
])
def test_a_bad_hex_file_is_one_line_and_avrdude_never_runs(fake_avrdude, tmp_path, capsys, make,
                                                            complaint) -> None:
    folder = tmp_path / "files"
    folder.mkdir()
    path = make(folder)
    assert main(["flash", "--port", "/dev/ttyACM0", "--hex", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("stiffgrip flash: ")
    assert complaint in err and str(path) in err
    assert calls(fake_avrdude) == []


def test_an_unreadable_hex_file_is_one_line(fake_avrdude, hex_file, monkeypatch,
                                           capsys) -> None:
    # chmod cannot stop root (who runs the tests in CI) reading a file: the refusal is faked,
    # for that file only (the CLI reads its own package files, e.g. the object catalogue).
    opened = Path.open

    def refuse(self: Path, *args: object, **kwargs: object):
        if self == hex_file:
            raise PermissionError(13, "Permission denied", str(self))
        return opened(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    assert main(["flash", "--port", "/dev/ttyACM0", "--hex", str(hex_file)]) == 2
    err = capsys.readouterr().err
    assert err == (f"stiffgrip flash: cannot read {hex_file}: Permission denied; check its "
                   "permissions\n")
    assert calls(fake_avrdude) == []


def test_the_real_avrdude_failing_on_a_missing_port_is_its_error_line(hex_file, capsys) -> None:
    """Debian's avrdude (host/bootstrap.sh installs it): its real output, not a stand-in's."""
    require_tools("avrdude")
    port = "/dev/stiffgrip-no-such-port"
    assert main(["flash", "--port", port, "--hex", str(hex_file)]) == 1
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert message.startswith("stiffgrip flash: avrdude failed (exit 1): ")
    quoted = message.split("(exit 1): ", 1)[1].split("; check", 1)[0]
    assert port in quoted and "Thank you" not in quoted  # avrdude's own words on the port


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path
