"""The CLI's validation layer (`stiffgrip.argument_types`): a number out of range, NaN or an
infinity, given to any command, is a one-line usage error naming the option (exit status 2),
before any work starts: never a traceback, a hang or a silent default."""

from __future__ import annotations

import argparse

import pytest

from stiffgrip.argument_types import SEED_LIMIT, number, seed
from stiffgrip.cli.main import main

BAD_ARGUMENTS = [
    (["session", "--fast", "--seed", "-1"], "--seed"),
    (["session", "--fast", "--seed", str(SEED_LIMIT)], "--seed"),
    (["session", "--fast", "--soften-at", "nan"], "--soften-at"),
    (["session", "--fast", "--soften-at", "-1"], "--soften-at"),
    (["calibrate", "force", "--sim", "--seed", "-1"], "--seed"),
    (["calibrate", "force", "--sim", "--place-time", "nan"], "--place-time"),
    (["calibrate", "force", "--sim", "--place-time", "-5"], "--place-time"),
    (["calibrate", "force", "--sim", "--cycles", "-1"], "--cycles"),
    (["calibrate", "force", "--sim", "--samples", "0"], "--samples"),
    (["calibrate", "gripper", "--sim", "--seed", "-1", "--config", "c.toml", "--out", "o"],
     "--seed"),
    *[(["calibrate", "gripper", "--sim", "--start-cm", value, "--config", "c.toml", "--out",
        "o"], "--start-cm") for value in ("nan", "-1", "100")],
    *[(["calibrate", "camera", "--board", "9x6", "--square", value, "--out", "x.json",
        "--images", "d"], "--square") for value in ("inf", "1e308", "0", "nan")],
    (["calibrate", "camera", "--board", "9x6", "--square", "0.025", "--out", "x.json",
      "--images", "d", "--max-view-error", "nan"], "--max-view-error"),
    (["calibrate", "camera", "--board", "9x6", "--square", "0.025", "--out", "x.json",
      "--images", "d", "--min-views", "-1"], "--min-views"),
    (["calibrate", "stereo", "--board", "9x6", "--square", "0.025", "--out", "x.json",
      "--left", "l", "--right", "r", "--intrinsics-left", "a", "--intrinsics-right", "b",
      "--min-pairs", "-1"], "--min-pairs"),
    (["experiment", "stiffness", "--seed", "-1"], "--seed"),
    (["experiment", "reach", "--seed", "-1", "--out", "o"], "--seed"),
    (["experiment", "fusion", "--runs", "0"], "--runs"),
    (["monitor", "--port", "sim:firmware", "--seconds", "nan"], "--seconds"),
    (["monitor", "--port", "sim:firmware", "--baud", "-1"], "--baud"),
    (["emulate", "firmware", "--force-n", "nan"], "--force-n"),
    (["emulate", "rig", "--seed", "-1"], "--seed"),
    (["vision", "detect", "x.jpg", "--value-min", "300"], "--value-min"),
]


@pytest.mark.parametrize("argv, option", BAD_ARGUMENTS,
                         ids=[" ".join(argv) for argv, _ in BAD_ARGUMENTS])
def test_a_bad_number_is_a_one_line_usage_error(argv, option, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("stiffgrip") and f"argument {option}" in error
    assert "Traceback" not in error


def test_number_keeps_good_values_and_names_its_bounds() -> None:
    positive = number(above=0)
    assert positive("2.5") == 2.5
    whole = number(int, at_least=1, at_most=3)
    assert whole("3") == 3 and isinstance(whole("3"), int)
    for text in ("0", "-1", "nan", "inf", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="give a number above 0"):
            positive(text)
    with pytest.raises(argparse.ArgumentTypeError, match="whole number at least 1 and at most 3"):
        whole("2.5")
    assert seed("0") == 0 and seed(str(SEED_LIMIT - 1)) == SEED_LIMIT - 1


@pytest.fixture()
def binary_file(tmp_path):
    path = tmp_path / "bad.bin"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x01garbage")
    return path


def _one_line_error(argv: list[str], capsys) -> str:
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse
        code = exited.code
    assert code not in (0, None)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    return lines[0]


def test_a_binary_file_as_any_config_is_named_in_one_line(binary_file, tmp_path,
                                                          capsys) -> None:
    left, right = tmp_path / "l", tmp_path / "r"
    left.mkdir()
    right.mkdir()
    rig = tmp_path / "rig.toml"
    rig.write_text(f'[force]\nport = "sim:firmware"\n[dynamixel]\nport = "sim:dynamixel"\n'
                   f'bus_file = "{binary_file}"\n')
    estimation_rig = tmp_path / "rig2.toml"
    estimation_rig.write_text('[force]\nport = "sim:firmware"\n[dynamixel]\nport = '
                              f'"sim:dynamixel"\n[estimation]\nfile = "{binary_file}"\n')
    commands = [
        ["replay", str(binary_file), "--config", str(binary_file)],  # the config is read first
        ["session", "--rig", str(binary_file)],
        ["session", "--rig", str(rig)],
        ["session", "--rig", str(estimation_rig)],
        ["calibrate", "gripper", "--sim", "--config", str(binary_file), "--out",
         str(tmp_path / "g")],
        ["calibrate", "stereo", "--board", "9x6", "--square", "0.025", "--out",
         str(tmp_path / "s.json"), "--left", str(left), "--right", str(right),
         "--intrinsics-left", str(binary_file), "--intrinsics-right", str(binary_file)],
        ["experiment", "fusion", "--runs", "1", "--config", str(binary_file), "--out",
         str(tmp_path / "f")],
    ]
    for argv in commands:
        message = _one_line_error(argv, capsys)
        assert "bad.bin" in message and "not a text file" in message, (argv, message)


def test_an_intrinsics_file_that_is_a_list_or_holds_nan_is_refused(tmp_path) -> None:
    from stiffgrip.vision.camera_model import CameraIntrinsics
    from stiffgrip.vision.errors import CalibrationError

    listed = tmp_path / "list.json"
    listed.write_text("[1, 2, 3]")
    with pytest.raises(CalibrationError, match="holds a JSON list, not an object"):
        CameraIntrinsics.load(listed)
    nan = tmp_path / "nan.json"
    nan.write_text('{"format": "stiffgrip-camera-intrinsics", "version": 1, '
                   '"camera_matrix": [[NaN, 0, 320], [0, 600, 240], [0, 0, 1]], '
                   '"dist_coeffs": [0, 0, 0, 0, 0], "image_size_px": [640, 480]}')
    with pytest.raises(CalibrationError, match="NaN is not a number JSON allows"):
        CameraIntrinsics.load(nan)
