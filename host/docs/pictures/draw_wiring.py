"""Draws the pictures of host/docs/setup.md from the code's own values, so that a picture
cannot say one thing while the code assumes another:

- force_board.png: the FlexiForce divider and the RC low-pass filter to A0
  (`sim.force_sensor.SensorChainParams`, the firmware's ADC channel in firmware/src/board.h);
- dynamixel_chain.png: PC, U2D2, power hub and the five servos on one TTL chain
  (`devices.dynamixel.config.BusConfig.default_rig`, the bus's protocol and baud);
- camera_placement.png: the stereo pair and the front camera, side and top views
  (`vision.synthetic_rig`, the front camera's distance in `gripper_model`, the arm's
  `kinematics.ArmGeometry`, the simulated rig's target).

    python host/docs/pictures/draw_wiring.py [--out DIR]

It writes the three PNG files and drawn_values.json (every value drawn, SI units) into DIR,
by default beside itself, and prints the values. tests/test_setup_docs.py draws them afresh
and compares the values with the committed drawn_values.json: when the code's values change,
run this script again and commit what it writes.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no display

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, FancyBboxPatch, Polygon, Rectangle

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[2]
sys.path.insert(0, str(REPO_ROOT / "host"))  # run from a checkout without installing

from stiffgrip.devices.dynamixel.bus import PROTOCOL_VERSION  # noqa: E402
from stiffgrip.devices.dynamixel.config import BusConfig  # noqa: E402
from stiffgrip.gripper_model import CameraConfig  # noqa: E402
from stiffgrip.kinematics import ArmGeometry, forward  # noqa: E402
from stiffgrip.session.rigs.rig_config import DEFAULT_BLOCK_SIZE_M  # noqa: E402
from stiffgrip.sim.force_sensor import (  # noqa: E402
    SensorChainParams,
    adc_counts,
    divider_voltage_v,
)
from stiffgrip.sim.rig_cameras import MARKER_RADIUS_M  # noqa: E402
from stiffgrip.sim.rig_world import SimRigParams  # noqa: E402
from stiffgrip.vision.synthetic_rig import front_camera, stereo_cameras  # noqa: E402

PICTURES = ("force_board.png", "dynamixel_chain.png", "camera_placement.png")
VALUES_FILE = "drawn_values.json"
BOARD_HEADER = REPO_ROOT / "firmware" / "src" / "board.h"
# The code gives the RC filter as one time constant (SensorChainParams.rc_tau_s, documented
# there as 10 kOhm * 100 nF); the capacitor drawn is the one this resistor needs for it.
FILTER_RESISTOR_OHM = 10e3
# The servos' rated supply: the speeds and torques of devices/dynamixel/tables.py are at 12 V.
SERVO_SUPPLY_V = 12.0
FORCES_TABULATED_N = (0.0, 5.0, 15.0, 50.0, 100.0)
RED = "#d62728"
WIRE = "#222222"
DPI = 110


# ------------------------------------------------------------------------------- the values
def adc_channel() -> int:
    """The firmware's ADC input (SG_ADC_CHANNEL in firmware/src/board.h)."""
    match = re.search(r"#define\s+SG_ADC_CHANNEL\s+(\d+)", BOARD_HEADER.read_text())
    if match is None:
        raise SystemExit(f"{BOARD_HEADER}: no SG_ADC_CHANNEL; update this script")
    return int(match.group(1))


def force_board_values() -> dict[str, Any]:
    chain = SensorChainParams()
    sensor = chain.flexiforce
    capacitor_f = chain.rc_tau_s / FILTER_RESISTOR_OHM
    table = []
    for force_n in FORCES_TABULATED_N:
        volts = divider_voltage_v(sensor.ideal_conductance_s(force_n), chain.rref_ohm,
                                  chain.vcc_v)
        table.append({"force_n": force_n, "sensor_ohm": 1.0 / sensor.ideal_conductance_s(force_n),
                      "a0_v": volts, "counts": adc_counts(volts * 1000.0, chain.avcc_mv)})
    return {"supply_v": chain.vcc_v, "divider_ohm": chain.rref_ohm,
            "filter_resistor_ohm": FILTER_RESISTOR_OHM, "filter_capacitor_f": capacitor_f,
            "rc_tau_s": chain.rc_tau_s, "cutoff_hz": 1.0 / (2.0 * math.pi * chain.rc_tau_s),
            "adc_channel": adc_channel(), "readings": table}


def dynamixel_values() -> dict[str, Any]:
    bus = BusConfig.default_rig()
    return {"protocol": PROTOCOL_VERSION, "baud": bus.baud, "supply_v": SERVO_SUPPLY_V,
            "servos": [{"name": s.name, "id": s.id, "model": s.model} for s in bus.servos]}


def eye_m(camera: Any) -> np.ndarray:
    """A synthetic camera's centre in the base frame, m."""
    pose = camera.camera_from_world
    return -pose.rotation.T @ pose.translation_m


def table_footprint_m(camera: Any) -> list[list[float]]:
    """Where the image's four corners meet the table (z = 0), m, distortion aside."""
    width, height = camera.intrinsics.image_size_px
    inverse_k = np.linalg.inv(camera.intrinsics.camera_matrix)
    rotation = camera.camera_from_world.rotation
    centre = eye_m(camera)
    corners = []
    for u, v in ((0, 0), (width, 0), (width, height), (0, height)):
        ray = rotation.T @ (inverse_k @ np.array([u, v, 1.0]))
        corners.append(list(centre + ray * (-centre[2] / ray[2])))
    return corners


def arm_points_m(geometry: ArmGeometry, pose_rad: tuple[float, ...]) -> list[list[float]]:
    """The base, shoulder, elbow, wrist and grasp point at pose_rad, m (base frame): the
    kinematics docstring's chain, point by point, so the arm can be drawn."""
    yaw, shoulder, elbow, wrist = pose_rad
    lengths = (geometry.upper_arm_m, geometry.forearm_m, geometry.tool_m)
    r, z, pitch = 0.0, geometry.base_height_m, 0.0
    points = [[0.0, 0.0, 0.0], [0.0, 0.0, z]]
    for length, joint in zip(lengths, (shoulder, elbow, wrist), strict=True):
        pitch += joint
        r += length * math.sin(pitch)
        z += length * math.cos(pitch)
        points.append([r * math.cos(yaw), r * math.sin(yaw), z])
    tool = forward(np.asarray(pose_rad), geometry)
    if not np.allclose(points[-1], tool, atol=1e-12):
        raise SystemExit("the arm drawn does not end where kinematics.forward says; update "
                         "arm_points_m")
    return points


def camera_values() -> dict[str, Any]:
    rig = SimRigParams()
    left, right = stereo_cameras(look_at_m=rig.stereo_look_at_m)
    left_eye, right_eye = eye_m(left), eye_m(right)
    front_default = inspect.signature(front_camera).parameters["distance_m"].default
    geometry = ArmGeometry()
    arm = arm_points_m(geometry, rig.target_pose_rad)
    return {
        "stereo_left_m": list(left_eye), "stereo_right_m": list(right_eye),
        "stereo_height_m": float((left_eye[2] + right_eye[2]) / 2),
        "stereo_baseline_m": float(np.linalg.norm(left_eye - right_eye)),
        "stereo_look_at_m": list(rig.stereo_look_at_m),
        "stereo_left_footprint_m": table_footprint_m(left),
        "stereo_right_footprint_m": table_footprint_m(right),
        "front_distance_m": sorted({float(front_default), CameraConfig().distance_m}),
        "arm_points_m": arm, "grasp_point_m": arm[-1],
        "arm_lengths_m": [geometry.base_height_m, geometry.upper_arm_m, geometry.forearm_m,
                          geometry.tool_m],
        "block_size_m": list(DEFAULT_BLOCK_SIZE_M),
        "marker_diameter_m": 2 * MARKER_RADIUS_M,
    }


def rounded(value: Any) -> Any:
    """Floats to 9 significant digits: the values compare equal on every machine."""
    if isinstance(value, float):
        return float(f"{value:.9g}")
    if isinstance(value, np.floating):
        return rounded(float(value))
    if isinstance(value, dict):
        return {key: rounded(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(item) for item in value]
    return value


def all_values() -> dict[str, Any]:
    return rounded({"force_board": force_board_values(), "dynamixel": dynamixel_values(),
                    "cameras": camera_values()})


# ---------------------------------------------------------------------- schematic symbols
def wire(ax: Axes, *points: tuple[float, float], color: str = WIRE) -> None:
    xs, ys = zip(*points, strict=True)
    ax.plot(xs, ys, color=color, lw=1.6, solid_capstyle="round")


def dot(ax: Axes, x: float, y: float) -> None:
    ax.add_patch(Circle((x, y), 0.06, color=WIRE, zorder=3))


def resistor(ax: Axes, start: tuple[float, float], end: tuple[float, float],
             arrow: bool = False) -> None:
    """A zigzag resistor from start to end (a variable one, with an arrow, for the sensor)."""
    p0, p1 = np.asarray(start, float), np.asarray(end, float)
    along = p1 - p0
    normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)
    lead = 0.25
    points = [p0, p0 + along * lead]
    for k in range(1, 12):
        side = 0.0 if k == 11 else (1 if k % 2 else -1)
        points.append(p0 + along * (lead + (1 - 2 * lead) * k / 11) + normal * 0.13 * side)
    points.append(p1)
    wire(ax, *[tuple(p) for p in points])
    if arrow:
        middle = (p0 + p1) / 2
        tail = middle - along * 0.3 - normal * 0.35
        head = middle + along * 0.3 + normal * 0.35
        ax.annotate("", xy=tuple(head), xytext=tuple(tail),
                    arrowprops={"arrowstyle": "-|>", "color": RED, "lw": 1.4})


def capacitor(ax: Axes, top: tuple[float, float], bottom: tuple[float, float]) -> None:
    """A vertical capacitor between top and bottom."""
    x, y_top = top
    y_bottom = bottom[1]
    middle = (y_top + y_bottom) / 2
    wire(ax, (x, y_top), (x, middle + 0.07))
    wire(ax, (x, middle - 0.07), (x, y_bottom))
    for y in (middle + 0.07, middle - 0.07):
        ax.plot([x - 0.25, x + 0.25], [y, y], color=WIRE, lw=2.6)


def ground(ax: Axes, x: float, y: float) -> None:
    for k, half in enumerate((0.25, 0.16, 0.07)):
        ax.plot([x - half, x + half], [y - 0.1 * k, y - 0.1 * k], color=WIRE, lw=1.6)


def box(ax: Axes, x: float, y: float, width: float, height: float, text: str,
        color: str = "#eef3fb", size: float = 9.5) -> None:
    ax.add_patch(FancyBboxPatch((x, y), width, height, boxstyle="round,pad=0.02,rounding_size=0.1",
                                facecolor=color, edgecolor=WIRE, lw=1.2))
    ax.text(x + width / 2, y + height / 2, text, ha="center", va="center", fontsize=size)


def si(value: float, unit: str) -> str:
    """1e4 -> '10 kΩ' style, for the labels."""
    for factor, prefix in ((1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"),
                           (1e-9, "n")):
        if abs(value) >= factor * 0.9999:
            return f"{value / factor:.3g} {prefix}{unit}"
    return f"{value / 1e-12:.3g} p{unit}"


# ------------------------------------------------------------------------------- pictures
def draw_force_board(values: dict[str, Any], path: Path) -> None:
    v = values
    figure, ax = plt.subplots(figsize=(9.6, 6.4))
    top, node, bottom = 4.0, 2.0, 0.0
    sensor_x, filter_node_x, pin_x = 2.0, 6.0, 8.4
    # The 5 V rail and the ground rail, to the board's pins.
    wire(ax, (sensor_x, top), (pin_x, top))
    wire(ax, (sensor_x, bottom), (pin_x, bottom))
    # FlexiForce from 5 V to the divider node, R_ref from there to ground.
    resistor(ax, (sensor_x, top), (sensor_x, node), arrow=True)
    resistor(ax, (sensor_x, node), (sensor_x, bottom))
    dot(ax, sensor_x, node)
    dot(ax, sensor_x, top)
    dot(ax, sensor_x, bottom)
    unloaded, heavy = v["readings"][0], v["readings"][-1]
    ax.text(sensor_x - 0.35, (top + node) / 2,
            "FlexiForce A201\n(its two outer pins;\nthe middle one is unused)\n"
            f"Rs ≥ {si(unloaded['sensor_ohm'], 'Ω')} unloaded,\n"
            f"≈ {si(heavy['sensor_ohm'], 'Ω')} at {heavy['force_n']:g} N",
            ha="right", va="center", fontsize=9)
    ax.text(sensor_x - 0.35, (node + bottom) / 2,
            f"R_ref = {si(v['divider_ohm'], 'Ω')}\n(divider, to GND)", ha="right", va="center",
            fontsize=9)
    # The RC low-pass: R in series, C to ground, its output to A0.
    wire(ax, (sensor_x, node), (3.4, node))
    resistor(ax, (3.4, node), (5.2, node))
    wire(ax, (5.2, node), (pin_x, node))
    dot(ax, filter_node_x, node)
    capacitor(ax, (filter_node_x, node), (filter_node_x, bottom))
    dot(ax, filter_node_x, bottom)
    ax.text(4.3, node + 0.35, f"R = {si(v['filter_resistor_ohm'], 'Ω')}", ha="center",
            fontsize=9)
    ax.text(filter_node_x + 0.35, (node + bottom) / 2, f"C = {si(v['filter_capacitor_f'], 'F')}",
            ha="left", va="center", fontsize=9)
    ax.text(4.6, node - 0.55, "RC low-pass", ha="center", fontsize=8.5, style="italic",
            color="#555555")
    wire(ax, (5.0, bottom), (5.0, bottom - 0.25))
    ground(ax, 5.0, bottom - 0.25)
    # The board.
    ax.add_patch(FancyBboxPatch((pin_x, -0.6), 2.6, 5.2,
                                boxstyle="round,pad=0.02,rounding_size=0.15",
                                facecolor="#e3f1ee", edgecolor=WIRE, lw=1.2))
    ax.text(pin_x + 1.3, 4.85, "Arduino Uno", ha="center", fontsize=11, weight="bold")
    for y, label in ((top, f"5V  (= AVcc, {v['supply_v']:g} V)"),
                     (node, f"A{v['adc_channel']}  (ADC{v['adc_channel']})"),
                     (bottom, "GND")):
        ax.add_patch(Rectangle((pin_x - 0.08, y - 0.08), 0.16, 0.16, color=WIRE))
        ax.text(pin_x + 0.2, y, label, va="center", fontsize=9.5)
    ax.text(pin_x + 1.3, 1.0, "ADC reference: AVcc\n(the same 5 V feeds\nthe divider: the\n"
            "reading is a ratio)", ha="center", va="center", fontsize=8.5, color="#333333")
    # The numbers a user can check with a multimeter.
    rows = "\n".join(f"{r['force_n']:>5g} N   Rs {si(r['sensor_ohm'], 'Ω'):>9}   "
                     f"A0 {r['a0_v']:.3f} V   {r['counts']:>4d} counts"
                     for r in v["readings"])
    ax.text(0.0, -1.0,
            f"V(A0) = {v['supply_v']:g} V · R_ref / (R_ref + Rs)     "
            f"τ = R·C = {v['rc_tau_s'] * 1e3:.3g} ms,  f_c = 1/(2πτ) = {v['cutoff_hz']:.0f} Hz\n"
            "the code's sensor law (sim.force_sensor), at a steady force:\n" + rows,
            ha="left", va="top", fontsize=8.5, family="monospace")
    ax.set_xlim(-2.6, 11.3)
    ax.set_ylim(-3.9, 5.3)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("The force board: FlexiForce divider and RC filter to A0", fontsize=12)
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)


def draw_dynamixel_chain(values: dict[str, Any], path: Path) -> None:
    v = values
    figure, ax = plt.subplots(figsize=(11.5, 5.4))
    box(ax, 0.0, 3.0, 1.8, 1.2, "PC\n(USB)")
    box(ax, 3.0, 3.0, 2.0, 1.2, "U2D2\n(USB to TTL)")
    box(ax, 6.4, 3.0, 2.4, 1.2, "U2D2 Power Hub\n(or SMPS2Dynamixel)")
    box(ax, 10.0, 3.0, 2.4, 1.2, f"{v['supply_v']:g} V DC supply\n5 A or more", color="#fdf0e0")
    wire(ax, (1.8, 3.6), (3.0, 3.6))
    ax.text(2.4, 3.75, "USB", ha="center", fontsize=8.5)
    wire(ax, (5.0, 3.6), (6.4, 3.6))
    ax.text(5.7, 3.75, "3-pin TTL", ha="center", fontsize=8.5)
    wire(ax, (10.0, 3.6), (8.8, 3.6), color=RED)
    ax.text(9.4, 3.75, f"{v['supply_v']:g} V in", ha="center", fontsize=8.5, color=RED)
    servos = v["servos"]
    spacing = 2.5
    for k, servo in enumerate(servos):
        x = 0.3 + k * spacing
        color = "#eaf5e4" if servo["model"].startswith("MX") else "#eef3fb"
        box(ax, x, 0.4, 1.9, 1.3, f"ID {servo['id']}\n{servo['name']}\n{servo['model']}",
            color=color, size=9)
        if k:
            wire(ax, (x - spacing + 1.9, 1.05), (x, 1.05))
    # The hub's TTL port down to the first servo.
    wire(ax, (7.6, 3.0), (7.6, 2.4), (-0.3, 2.4), (-0.3, 1.05), (0.3, 1.05))
    ax.text(3.5, 2.5, "3-pin TTL cables, daisy-chained (each servo has two ports; either "
            "one goes on)", ha="center", va="bottom", fontsize=8.5)
    ax.text(6.0, -0.3,
            f"Protocol {v['protocol']:.1f} at {v['baud']:,} bps, one ID per servo; the cable's "
            f"pins: GND, VDD ({v['supply_v']:g} V), DATA.\nThe U2D2 powers nothing: the servos "
            "take their power from the hub. Plug and unplug cables with the supply off.",
            ha="center", va="top", fontsize=9)
    ax.set_xlim(-0.8, 12.8)
    ax.set_ylim(-1.3, 4.6)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("The Dynamixel bus: one TTL chain from the U2D2", fontsize=12)
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)


def _camera_icon(ax: Axes, at: tuple[float, float], toward: tuple[float, float],
                 color: str = "#1f4e9c") -> None:
    """A small camera body at `at` whose lens faces `toward` (plot units, m)."""
    centre, target = np.asarray(at), np.asarray(toward)
    forward_dir = (target - centre) / np.linalg.norm(target - centre)
    side = np.array([-forward_dir[1], forward_dir[0]])
    size = 0.018
    body = [centre + side * size - forward_dir * size, centre - side * size - forward_dir * size,
            centre - side * size + forward_dir * size * 0.4,
            centre + side * size + forward_dir * size * 0.4]
    ax.add_patch(Polygon(body, closed=True, facecolor=color, edgecolor=color, zorder=4))
    lens = [centre + forward_dir * size * 0.4 + side * size * 0.5,
            centre + forward_dir * size * 1.1 + side * size * 0.9,
            centre + forward_dir * size * 1.1 - side * size * 0.9,
            centre + forward_dir * size * 0.4 - side * size * 0.5]
    ax.add_patch(Polygon(lens, closed=True, facecolor=color, edgecolor=color, zorder=4))


def _camera_from_above(ax: Axes, at: tuple[float, float], color: str = "#1f4e9c") -> None:
    """A downward-looking camera seen from above: its body and its lens's circle."""
    size = 0.02
    ax.add_patch(Rectangle((at[0] - size, at[1] - size * 0.7), 2 * size, 1.4 * size,
                           facecolor=color, edgecolor=color, zorder=4))
    ax.add_patch(Circle(at, size * 0.5, facecolor="white", edgecolor=color, zorder=5))


def _dimension(ax: Axes, start: tuple[float, float], end: tuple[float, float], text: str,
               offset: tuple[float, float] = (0.0, 0.0), **text_options: Any) -> None:
    ax.annotate("", xy=end, xytext=start,
                arrowprops={"arrowstyle": "<->", "color": "#444444", "lw": 1.0})
    middle = ((start[0] + end[0]) / 2 + offset[0], (start[1] + end[1]) / 2 + offset[1])
    ax.text(*middle, text, fontsize=8.5, color="#222222", **text_options)


def draw_camera_placement(values: dict[str, Any], path: Path) -> None:
    v = values
    left, right = np.asarray(v["stereo_left_m"]), np.asarray(v["stereo_right_m"])
    look_at = np.asarray(v["stereo_look_at_m"])
    arm = np.asarray(v["arm_points_m"])
    grasp = np.asarray(v["grasp_point_m"])
    near, far = v["front_distance_m"][0], v["front_distance_m"][-1]
    yaw = math.atan2(grasp[1], grasp[0])
    radial = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    front = grasp + radial * far  # in front of the jaw tips, looking back along the tool
    block = np.asarray(v["block_size_m"])
    figure, (side, top) = plt.subplots(1, 2, figsize=(12.5, 5.6), layout="constrained")

    # Side view: looking along the stereo baseline (+y), x away from the robot, z up.
    side.axhline(0.0, color="#8b6b4a", lw=3)
    side.text(0.54, 0.008, "table", fontsize=8.5, color="#8b6b4a", ha="right")
    side.add_patch(Rectangle((-0.05, -0.005), 0.1, 0.02, color="#777777"))
    side.plot(arm[1:, 0], arm[1:, 2], "-o", color="#555555", lw=5, ms=6, solid_capstyle="round")
    side.plot([0.0, 0.0], [0.0, arm[1, 2]], color="#555555", lw=7)
    stand_top = grasp[2] - block[2] / 2
    side.add_patch(Rectangle((grasp[0] - 0.015, 0.0), 0.03, stand_top, facecolor="#cccccc",
                             edgecolor="#999999"))
    side.add_patch(Rectangle((grasp[0] - block[0] / 2, stand_top), block[0], block[2],
                             color=RED, zorder=3))
    side.text(grasp[0] + 0.03, stand_top - 0.035, "red block\non a stand", fontsize=8.5,
              color=RED)
    eye = (left + right) / 2
    for corner in np.asarray(v["stereo_left_footprint_m"]):
        side.plot([eye[0], corner[0]], [eye[2], 0.0], color="#9bb5e0", lw=0.8)
    side.plot([eye[0], look_at[0]], [eye[2], look_at[2]], "--", color="#1f4e9c", lw=1.0)
    _camera_icon(side, (eye[0], eye[2]), (look_at[0], look_at[2]))
    side.text(eye[0] + 0.03, eye[2] + 0.012, "stereo pair (left and right,\none behind the "
              "other), looking down", fontsize=8.5)
    side.plot([-0.085, eye[0] - 0.02], [eye[2], eye[2]], ":", color="#444444", lw=0.8)
    _dimension(side, (-0.08, 0.0), (-0.08, eye[2]), f"{v['stereo_height_m']:.2f} m",
               offset=(0.008, 0.0), ha="left", va="center")
    _dimension(side, (grasp[0], grasp[2] + 0.06), (front[0], grasp[2] + 0.06),
               f"{near:.2f}-{far:.2f} m", offset=(0.0, 0.008), ha="center")
    _camera_icon(side, (front[0], front[2]), (grasp[0], grasp[2]))
    side.text(front[0] - 0.02, front[2] - 0.05, "front camera,\nat the jaw's height,\n"
              "facing the jaw tips", fontsize=8.5, ha="center", va="top")
    side.text(-0.01, arm[1, 2] / 2, "arm", fontsize=8.5, color="#555555", ha="right")
    side.set_xlim(-0.12, 0.62)
    side.set_ylim(-0.03, 0.56)
    side.set_aspect("equal")
    side.set_xlabel("x (m), away from the robot")
    side.set_ylabel("z (m), up from the table")
    side.set_title("side view (along the stereo baseline)", fontsize=10.5)
    side.grid(alpha=0.25)

    # Top view: looking down, x away from the robot, y to its left.
    for footprint, label in ((v["stereo_left_footprint_m"], "left"),
                             (v["stereo_right_footprint_m"], "right")):
        corners = np.asarray(footprint)[:, :2]
        top.add_patch(Polygon(corners, closed=True, fill=False, edgecolor="#9bb5e0",
                              ls="--" if label == "right" else "-", lw=1.0))
    top.text(0.38, -0.1, "what the stereo cameras\nsee of the table", fontsize=8,
             color="#4a6fb0", ha="right", va="bottom")
    for camera_eye, label in ((left, "left"), (right, "right")):
        _camera_from_above(top, (camera_eye[0], camera_eye[1]))
        top.text(camera_eye[0] - 0.03, camera_eye[1], f"stereo {label}\n(looking down)",
                 fontsize=8.5, ha="right", va="center")
    top.plot([left[0] - 0.02, -0.115], [left[1], left[1]], ":", color="#444444", lw=0.8)
    top.plot([right[0] - 0.02, -0.115], [right[1], right[1]], ":", color="#444444", lw=0.8)
    _dimension(top, (-0.105, left[1]), (-0.105, right[1]),
               f"baseline\n{v['stereo_baseline_m']:.2f} m", offset=(0.006, 0.0), ha="left",
               va="center")
    top.plot(*look_at[:2], "+", color="#1f4e9c", ms=12, mew=1.5, zorder=6)
    top.annotate("both look here\n(the block's place)", xy=tuple(look_at[:2]),
                 xytext=(look_at[0] + 0.1, look_at[1] - 0.13), fontsize=8, color="#1f4e9c",
                 arrowprops={"arrowstyle": "->", "color": "#1f4e9c", "lw": 0.8})
    top.add_patch(Circle((0.0, 0.0), 0.04, color="#777777"))
    top.plot(arm[1:, 0], arm[1:, 1], "-", color="#555555", lw=5, solid_capstyle="round")
    half = block[:2] / 2
    top.add_patch(Rectangle((grasp[0] - half[0], grasp[1] - half[1]), block[0], block[1],
                            angle=math.degrees(yaw), rotation_point="center", color=RED, zorder=3))
    # The jaws either side of the block, closing across the tool's direction.
    across = np.array([-radial[1], radial[0]])
    for sign in (1, -1):
        jaw_centre = grasp[:2] + across * sign * (half[1] + 0.006)
        top.plot([jaw_centre[0] - radial[0] * 0.02, jaw_centre[0] + radial[0] * 0.015],
                 [jaw_centre[1] - radial[1] * 0.02, jaw_centre[1] + radial[1] * 0.015],
                 color="#444444", lw=4, solid_capstyle="butt")
    marker = grasp[:2] + across * (half[1] + 0.006) + radial[:2] * 0.018
    top.add_patch(Circle(tuple(marker), max(v["marker_diameter_m"] / 2, 0.004), color=RED,
                         zorder=5))
    top.annotate(f"red marker ({v['marker_diameter_m'] * 1000:.0f} mm) on the jaw tip",
                 xy=tuple(marker), xytext=(marker[0] - 0.16, marker[1] + 0.2), fontsize=8.5,
                 arrowprops={"arrowstyle": "->", "color": "#444444", "lw": 0.8})
    _camera_icon(top, (front[0], front[1]), (grasp[0], grasp[1]))
    top.plot([grasp[0], front[0]], [grasp[1], front[1]], ":", color="#444444", lw=1.0)
    top.text(front[0], front[1] - 0.04, "front camera:\nthe jaws close\nacross its "
             "image", fontsize=8.5, ha="center", va="top")
    top.text(0.0, -0.07, "robot base", fontsize=8.5, ha="center")
    top.set_xlim(-0.12, 0.62)
    top.set_ylim(-0.2, 0.46)
    top.set_aspect("equal")
    top.set_xlabel("x (m), away from the robot")
    top.set_ylabel("y (m)")
    top.set_title("top view", fontsize=10.5)
    top.grid(alpha=0.25)
    figure.suptitle("Where the cameras go (the simulated rig's distances)", fontsize=12)
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)


def draw_all(out: Path) -> dict[str, Any]:
    """Draws the three pictures into out and writes the values they show; returns them."""
    out.mkdir(parents=True, exist_ok=True)
    values = all_values()
    draw_force_board(values["force_board"], out / PICTURES[0])
    draw_dynamixel_chain(values["dynamixel"], out / PICTURES[1])
    draw_camera_placement(values["cameras"], out / PICTURES[2])
    (out / VALUES_FILE).write_text(json.dumps(values, indent=2) + "\n", encoding="utf-8")
    return values


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE, metavar="DIR",
                        help="where the pictures go (default: beside this script)")
    args = parser.parse_args()
    values = draw_all(args.out)
    print(json.dumps(values, indent=2))
    print(f"wrote {', '.join(PICTURES)} and {VALUES_FILE} in {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
