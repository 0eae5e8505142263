"""Seeded front-camera scenes for the red-marker detector on hard surfaces (issue 14).

Positive scenes hold one red marker disc (an 8 mm sticker is about 15 px across at the front
camera's 25 cm; other sizes from 10 to 30 px) on pink, magenta, salmon, orange-red, wood and
skin-toned surfaces, or among large reddish regions (a reddish patch around or beside the
marker, a reddish object bigger than the marker). Negative scenes hold the same surfaces,
skin tones and orange objects, but no marker. Every frame gets its own lighting (gain, a
left-right gradient, white balance, light direction), blur, read and shot noise and sometimes
JPEG, all drawn from one seed. A positive scene is kept only if the sticker is clearly
visible: a CIE76 colour difference of at least VISIBLE_DELTA_E from the ring around it
(the marker on a dark red-brown board of nearly its own colour is left out).

Shared by tests/test_vision_marker_surfaces.py and bench/marker_bench.py.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from stiffgrip.vision.synthetic import (
    ORANGE_BGR,
    RED_BGR,
    Box,
    Clutter,
    Disc,
    ImagingEffects,
    Scene,
    SyntheticCamera,
)
from stiffgrip.vision.synthetic_rig import front_camera

Colour = tuple[int, int, int]
FOCAL_PX = 577.0  # the front camera's focal length (640 px over 58 deg)
DISTANCE_M = 0.25  # camera to the jaw face
MARKER_Y_M = 0.0015  # the sticker sits just in front of every surface, facing the camera
RIVAL_Y_M = 0.0025  # reddish objects lie between the surface and the sticker plane
SURFACE_Y_M = 0.004  # the front face of a surface patch

MARKER_REDS: tuple[Colour, ...] = (RED_BGR, (35, 30, 210), (25, 20, 185), (40, 35, 215))
SURFACES: dict[str, tuple[Colour, ...]] = {
    # OpenCV hue / saturation in the comments; the red bands are hue 170-179 and 0-10.
    "pink": ((180, 105, 255), (180, 100, 255), (203, 192, 255), (190, 150, 250)),  # 165-175
    "magenta": ((200, 60, 220), (110, 30, 220), (147, 20, 255), (160, 70, 230)),  # 154-167
    "salmon": ((114, 128, 250), (122, 150, 233), (80, 127, 255), (128, 128, 240)),  # 3-8, 120-175
    "orange_red": ((0, 69, 255), (20, 60, 230), (71, 99, 255)),  # 5-8, 184-255
    "wood": ((60, 110, 170), (40, 70, 130), (50, 60, 140), (60, 75, 150)),  # 3-14, 150-180
    "skin": ((140, 170, 230), (120, 150, 210), (60, 90, 150), (80, 110, 190)),  # 8-10, 100-155
}
RIVALS: tuple[Colour, ...] = (*SURFACES["salmon"], *SURFACES["pink"][:2], SURFACES["wood"][2],
                              SURFACES["skin"][3], (71, 99, 255))
ORANGES: tuple[Colour, ...] = (ORANGE_BGR, (20, 120, 240), (30, 130, 220), (0, 110, 230))
VISIBLE_DELTA_E = 15.0  # a positive scene is kept only when the sticker is this distinct (CIE76)
POSITIVE_KINDS = (*SURFACES, "reddish_regions")
NEGATIVE_KINDS = ("surfaces", "patches", "skin", "orange", "reddish_objects")


@dataclass(frozen=True)
class MarkerCase:
    """One frame: `truth_px` is the marker's silhouette centroid, None in a negative scene."""

    kind: str
    image: np.ndarray
    truth_px: tuple[float, float] | None
    diameter_px: float = 0.0


def marker_radius_m(diameter_px: float) -> float:
    return diameter_px * DISTANCE_M / (2.0 * FOCAL_PX)


def _pick(rng: np.random.Generator, colours: tuple[Colour, ...]) -> Colour:
    return colours[int(rng.integers(len(colours)))]


def _jitter(rng: np.random.Generator, colour: Colour, spread: float = 12.0) -> Colour:
    return tuple(int(np.clip(c + rng.normal(0.0, spread), 0, 255)) for c in colour)


def _effects(rng: np.random.Generator) -> ImagingEffects:
    return ImagingEffects(
        gain=float(rng.uniform(0.65, 1.25)),
        illumination_gradient=float(rng.uniform(-0.5, 0.5)),
        white_balance_bgr=tuple(float(rng.uniform(0.9, 1.1)) for _ in range(3)),
        blur_sigma_px=float(rng.uniform(0.3, 1.2)),
        noise_sigma_dn=float(rng.uniform(1.0, 5.0)),
        shot_noise_dn_per_dn=float(rng.uniform(0.0, 0.08)),
        jpeg_quality=int(rng.integers(60, 96)) if rng.random() < 0.3 else None,
    )


def _camera(rng: np.random.Generator, background: Colour, supersample: int) -> SyntheticCamera:
    reference = front_camera(distance_m=DISTANCE_M)
    return SyntheticCamera(reference.intrinsics, reference.camera_from_world, _effects(rng),
                           supersample, background)


def _light(rng: np.random.Generator) -> tuple[float, float, float]:
    # Front faces get 0.55 + 0.45 * (the light's +y share): from dim side light to full.
    return float(rng.uniform(-0.6, 0.6)), float(rng.uniform(0.1, 1.0)), float(rng.uniform(-1, 0))


def _spot(rng: np.random.Generator) -> tuple[float, float]:
    """A marker position (x, z) in metres, inside the central part of the view."""
    return float(rng.uniform(-0.095, 0.095)), float(rng.uniform(-0.04, 0.10))


def _diameter_px(rng: np.random.Generator) -> float:
    # Half the stickers are the 8 mm one (~15 px); the rest 10-30 px.
    return float(rng.uniform(13.5, 17.0) if rng.random() < 0.5 else rng.uniform(10.0, 30.0))


def _patch(name: str, x: float, z: float, size_x: float, size_z: float, colour: Colour) -> Box:
    return Box(name, (x, SURFACE_Y_M + 0.001, z), (size_x, 0.002, size_z), colour)


def _grain(rng: np.random.Generator, base: Colour) -> list[Box]:
    """Wood grain: thin vertical streaks a little darker or lighter than the board."""
    streaks = []
    for index in range(int(rng.integers(8, 16))):
        shade = rng.uniform(0.75, 1.15)
        colour = tuple(int(np.clip(c * shade, 0, 255)) for c in base)
        angle = rng.uniform(-0.15, 0.15)
        rotation = ((np.cos(angle), 0.0, np.sin(angle)), (0.0, 1.0, 0.0),
                    (-np.sin(angle), 0.0, np.cos(angle)))
        streaks.append(Box(f"grain{index}", (rng.uniform(-0.14, 0.14), SURFACE_Y_M, 0.03),
                           (rng.uniform(0.001, 0.006), 0.001, 0.26), colour, rotation))
    return streaks


def _rival(rng: np.random.Generator, name: str, x: float, z: float, diameter_px: float,
           colours: tuple[Colour, ...]) -> Box | Disc:
    """A reddish object 1.5-4 marker sizes across, centred at (x, z)."""
    size_m = 2 * marker_radius_m(diameter_px) * rng.uniform(1.5, 4.0)
    colour = _jitter(rng, _pick(rng, colours), 8.0)
    if rng.random() < 0.5:
        return Disc(name, (x, RIVAL_Y_M, z), (0, -1, 0), size_m / 2, colour)
    return Box(name, (x, RIVAL_Y_M + 0.0005, z), (size_m, 0.001, size_m * rng.uniform(0.5, 1.0)),
               colour)


def _beside(rng: np.random.Generator, x: float, z: float, distance_m: float) -> tuple[float, float]:
    angle = rng.uniform(0, 2 * np.pi)
    return x + distance_m * np.cos(angle), z + distance_m * np.sin(angle)


def _marker(rng: np.random.Generator, x: float, z: float, diameter_px: float) -> Disc:
    return Disc("marker", (x, MARKER_Y_M, z), (0, -1, 0), marker_radius_m(diameter_px),
                _jitter(rng, _pick(rng, MARKER_REDS), 5.0))


def _surface_scene(rng: np.random.Generator, kind: str, x: float, z: float,
                   diameter_px: float) -> tuple[Colour, list[Box | Disc]]:
    """The marker's surroundings for one surface kind: the whole background, or a large patch
    with the marker anywhere on it."""
    colour = _jitter(rng, _pick(rng, SURFACES[kind]))
    objects: list[Box | Disc] = []
    layout = rng.random()
    background = colour if layout < 0.5 else _jitter(rng, (110, 112, 108), 12.0)
    if layout >= 0.5:  # a patch 3-12 cm across, with the marker anywhere on it
        size_x, size_z = rng.uniform(0.03, 0.12, size=2)
        objects.append(_patch("surface", x + rng.uniform(-0.4, 0.4) * size_x,
                              z + rng.uniform(-0.4, 0.4) * size_z, size_x, size_z, colour))
    if kind == "wood":
        objects.extend(_grain(rng, colour))
    if rng.random() < 0.5:  # and a reddish object beside the marker
        gap_m = marker_radius_m(diameter_px) * rng.uniform(4.0, 9.0)
        objects.append(_rival(rng, "rival", *_beside(rng, x, z, gap_m), diameter_px, RIVALS))
    return background, objects


def _reddish_regions_scene(rng: np.random.Generator, x: float, z: float,
                           diameter_px: float) -> tuple[Colour, list[Box | Disc]]:
    """A neutral table with large reddish regions: a big patch around or beside the marker and
    one or two reddish objects bigger than the marker close to it."""
    background = _jitter(rng, (110, 112, 108), 12.0)
    size_x, size_z = rng.uniform(0.04, 0.10, size=2)
    offset = rng.uniform(-0.7, 0.7, size=2) * (size_x, size_z)
    objects: list[Box | Disc] = [_patch("patch", x + offset[0], z + offset[1], size_x, size_z,
                                        _jitter(rng, _pick(rng, RIVALS)))]
    for index in range(int(rng.integers(1, 3))):
        gap_m = marker_radius_m(diameter_px) * rng.uniform(4.0, 9.0)
        objects.append(_rival(rng, f"rival{index}", *_beside(rng, x, z, gap_m), diameter_px,
                              RIVALS))
    return background, objects


def positive_cases(per_kind: int, seed: int, supersample: int = 2) -> Iterator[MarkerCase]:
    """`per_kind` frames of each of POSITIVE_KINDS, each with one marker and its truth."""
    rng = np.random.default_rng(seed)
    for kind in POSITIVE_KINDS:
        made = 0
        while made < per_kind:
            x, z = _spot(rng)
            diameter = _diameter_px(rng)
            if kind == "reddish_regions":
                background, objects = _reddish_regions_scene(rng, x, z, diameter)
            else:
                background, objects = _surface_scene(rng, kind, x, z, diameter)
            clutter = Clutter(count=6, orange=1, pink=1) if rng.random() < 0.4 else None
            scene = Scene((*objects, _marker(rng, x, z, diameter)), clutter, _light(rng))
            frame = _camera(rng, background, supersample).render(scene, rng)
            case = MarkerCase(kind, frame.image, frame.truth.objects["marker"].centroid_px,
                              diameter)
            if marker_delta_e(case) >= VISIBLE_DELTA_E:
                made += 1
                yield case


def marker_delta_e(case: MarkerCase) -> float:
    """CIE76 colour difference between the marker's inner part and a ring one radius wide
    just outside it: how clearly a person sees the sticker on its surroundings."""
    assert case.truth_px is not None
    u, v = case.truth_px
    radius = case.diameter_px / 2
    reach = int(2 * radius + 6)
    x0, y0 = max(0, int(u) - reach), max(0, int(v) - reach)
    crop = case.image[y0:int(v) + reach + 1, x0:int(u) + reach + 1]
    lab = cv2.cvtColor(crop.astype(np.float32) / 255.0, cv2.COLOR_BGR2Lab)
    rows, cols = np.indices(crop.shape[:2])
    distance = np.hypot(cols + x0 - u, rows + y0 - v)
    inner = lab[distance < 0.6 * radius].mean(axis=0)
    ring = lab[(distance > radius + 2) & (distance < 2 * radius + 4)].mean(axis=0)
    return float(np.linalg.norm(inner - ring))


def _negative_surfaces(rng: np.random.Generator) -> tuple[Colour, list[Box | Disc]]:
    kind = _pick(rng, tuple(SURFACES))
    colour = _jitter(rng, _pick(rng, SURFACES[kind]))
    return colour, (_grain(rng, colour) if kind == "wood" else [])


def _negative_patches(rng: np.random.Generator) -> tuple[Colour, list[Box | Disc]]:
    objects: list[Box | Disc] = []
    for index in range(int(rng.integers(1, 4))):
        kind = _pick(rng, tuple(SURFACES))
        size_x, size_z = rng.uniform(0.03, 0.12, size=2)
        objects.append(_patch(f"patch{index}", *_spot(rng), size_x, size_z,
                              _jitter(rng, _pick(rng, SURFACES[kind]))))
    return _jitter(rng, (110, 112, 108), 12.0), objects


def _negative_skin(rng: np.random.Generator) -> tuple[Colour, list[Box | Disc]]:
    """A hand-like cluster: a palm and fingers of one skin tone."""
    colour = _jitter(rng, _pick(rng, SURFACES["skin"]), 8.0)
    x, z = _spot(rng)
    objects: list[Box | Disc] = [Box("palm", (x, RIVAL_Y_M, z), (0.05, 0.002, 0.05), colour)]
    for index in range(4):
        objects.append(Box(f"finger{index}", (x - 0.018 + 0.012 * index, RIVAL_Y_M, z + 0.045),
                           (0.01, 0.002, 0.04), colour))
    objects.append(Disc("fingertip", (x + 0.035, RIVAL_Y_M - 0.0005, z + 0.01), (0, -1, 0),
                        0.006, colour))
    return _jitter(rng, (110, 112, 108), 12.0), objects


def _negative_orange(rng: np.random.Generator) -> tuple[Colour, list[Box | Disc]]:
    objects: list[Box | Disc] = []
    for index in range(int(rng.integers(1, 3))):
        x, z = _spot(rng)
        objects.append(_rival(rng, f"orange{index}", x, z, rng.uniform(8.0, 20.0), ORANGES))
    return _jitter(rng, (110, 112, 108), 12.0), objects


def _negative_reddish_objects(rng: np.random.Generator) -> tuple[Colour, list[Box | Disc]]:
    """Large pink, salmon, wood and skin regions with smaller reddish objects on them."""
    background, objects = _negative_patches(rng)
    for index in range(int(rng.integers(1, 3))):
        x, z = _spot(rng)
        objects.append(_rival(rng, f"object{index}", x, z, rng.uniform(8.0, 20.0),
                              (*SURFACES["pink"], *SURFACES["magenta"], *SURFACES["skin"])))
    return background, objects


NEGATIVE_BUILDERS: dict[str, Callable[[np.random.Generator], tuple[Colour, list[Box | Disc]]]] = {
    "surfaces": _negative_surfaces,
    "patches": _negative_patches,
    "skin": _negative_skin,
    "orange": _negative_orange,
    "reddish_objects": _negative_reddish_objects,
}


def negative_cases(per_kind: int, seed: int, supersample: int = 2) -> Iterator[MarkerCase]:
    """`per_kind` marker-free frames of each of NEGATIVE_KINDS."""
    rng = np.random.default_rng(seed)
    for kind in NEGATIVE_KINDS:
        for _ in range(per_kind):
            background, objects = NEGATIVE_BUILDERS[kind](rng)
            clutter = Clutter(count=8, orange=2, pink=2) if rng.random() < 0.5 else None
            scene = Scene(tuple(objects), clutter, _light(rng))
            frame = _camera(rng, background, supersample).render(scene, rng)
            yield MarkerCase(kind, frame.image, None)


