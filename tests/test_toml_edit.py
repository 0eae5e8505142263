"""The in-place TOML edit the calibrations write with: every other line and comment kept,
multi-line values and arrays of tables handled, and files it cannot edit safely refused."""

from __future__ import annotations

import pytest

from stiffgrip.calibration.toml_edit import TomlEditError, edit_toml_file, edit_toml_text
from stiffgrip.toml_files import loads

TEXT = """\
# my rig
[dynamixel]
port = "/dev/ttyUSB0"  # the U2D2
retries = [   # a multi-line value
  3,
]
baud = 1000000

[cameras.front]
index = 2
jaw_axis = [1.0, 0.0]  # by eye

[[servo]]
name = "a"
[[servo]]
name = "b"
offset_deg = 0  # factory
"""


def test_keys_are_set_removed_and_added_in_place() -> None:
    text, document = edit_toml_text(TEXT, {
        "dynamixel": {"retries": None, "baud": None, "bus_file": "dynamixel.toml"},
        "cameras.front": {"jaw_axis": [0.99, 0.14], "p0_px": 201.5},
        "cameras": {"base_from_left": "b.json"},
        ("servo", 1): {"offset_deg": -7.5},
        "gripper": {"k_g_n_per_cm": 52.0},
    }, comments={"gripper": {"k_g_n_per_cm": "calibrated"}})
    assert loads(text) == document
    assert document["dynamixel"] == {"port": "/dev/ttyUSB0", "bus_file": "dynamixel.toml"}
    lines = text.splitlines()
    assert lines[0] == "# my rig" and 'port = "/dev/ttyUSB0"  # the U2D2' in lines
    assert "jaw_axis = [0.99, 0.14]  # by eye" in lines  # the line's own comment stays
    assert "offset_deg = -7.5  # factory" in lines and document["servo"][0] == {"name": "a"}
    # A new parent table goes before its sub-tables; a new table at the end.
    assert lines.index("[cameras]") < lines.index("[cameras.front]")
    assert lines[-2:] == ["[gripper]", "k_g_n_per_cm = 52.0  # calibrated"]


def test_a_table_written_inline_is_refused_not_damaged(tmp_path) -> None:
    path = tmp_path / "rig.toml"
    original = "[cameras]\nfront = { index = 2 }\n"
    path.write_text(original)
    with pytest.raises(TomlEditError, match="one key per line under their own"):
        edit_toml_file(path, {"cameras.front": {"p0_px": 3.0}})
    assert path.read_text() == original


def test_a_validation_failure_leaves_the_file_alone(tmp_path) -> None:
    path = tmp_path / "rig.toml"
    path.write_text(TEXT)

    def refuse(document):
        raise ValueError(f"no: {document['dynamixel']['baud']}")

    with pytest.raises(ValueError, match="no: 5"):
        edit_toml_file(path, {"dynamixel": {"baud": 5}}, validate=refuse)
    assert path.read_text() == TEXT
    with pytest.raises(TomlEditError, match="does not exist"):
        edit_toml_file(tmp_path / "none.toml", {"a": {"b": 1}})
    assert edit_toml_file(tmp_path / "new.toml", {"a": {"b": 1}}, create=True) == {"a": {"b": 1}}
