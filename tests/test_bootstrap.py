"""The set-up script behind `bash tests/run`: as a non-root user it says exactly what to install."""

from __future__ import annotations

import os
import subprocess

from conftest import REPO_ROOT


def test_non_root_gets_the_exact_install_command(tmp_path) -> None:
    # A stand-in `id` that reports a normal user, so the test does not depend on who runs it.
    fake_id = tmp_path / "id"
    fake_id.write_text("#!/bin/sh\necho 1000\n")
    fake_id.chmod(0o755)
    script = (
        f"source {REPO_ROOT / 'host' / 'bootstrap.sh'}; "
        "STIFFGRIP_DEBIAN_PACKAGES='bash stiffgrip-no-such-package'; "
        "stiffgrip_ensure_debian_packages"
    )
    result = subprocess.run(
        ["bash", "-c", script], capture_output=True, text=True,
        env={**os.environ, "PATH": f"{tmp_path}:{os.environ['PATH']}"},
    )
    assert result.returncode == 1
    assert "sudo apt-get install -y stiffgrip-no-such-package" in result.stderr
    assert "bash" not in result.stderr.split("install -y", 1)[1]  # installed ones are not listed


def test_nothing_to_do_when_everything_is_installed(tmp_path) -> None:
    script = (
        f"source {REPO_ROOT / 'host' / 'bootstrap.sh'}; "
        "STIFFGRIP_DEBIAN_PACKAGES='bash'; stiffgrip_ensure_debian_packages"
    )
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == ""


def test_the_list_holds_what_flashing_without_platformio_needs() -> None:
    """`make -C firmware` builds the hex and `stiffgrip flash --hex` uploads it with avrdude:
    the set-up installs both (host/docs/setup.md's offline path)."""
    script = f"source {REPO_ROOT / 'host' / 'bootstrap.sh'}; echo $STIFFGRIP_DEBIAN_PACKAGES"
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, check=True)
    packages = result.stdout.split()
    assert {"avrdude", "gcc-avr", "avr-libc", "arduino-core-avr", "make"} <= set(packages)
    assert len(packages) == len(set(packages))
