"""Red blob detection against the synthetic renderer's exact ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stiffgrip.vision import DetectorConfig, RedBlobDetector, RedBlobTracker
from stiffgrip.vision.synthetic import (
    JAW_GREY_BGR,
    ORANGE_BGR,
    PINK_BGR,
    Box,
    Clutter,
    Disc,
    ImagingEffects,
    Scene,
)
from stiffgrip.vision.synthetic_rig import front_camera

CLEAN = ImagingEffects()
NOISY = ImagingEffects(noise_sigma_dn=4.0, shot_noise_dn_per_dn=0.05, blur_sigma_px=1.2)
HARSH = ImagingEffects(noise_sigma_dn=4.0, blur_sigma_px=1.0, jpeg_quality=75, gain=0.75,
                       illumination_gradient=0.4, white_balance_bgr=(1.1, 1.0, 0.92))


def jaw_scene(x_m: float, z_m: float, radius_m: float, clutter: Clutter | None) -> Scene:
    """The jaw (a grey box) with the red marker disc on its face towards the front camera."""
    return Scene((Box("jaw", (x_m, 0.012, z_m), (0.03, 0.02, 0.045), JAW_GREY_BGR),
                  Disc("marker", (x_m, 0.0015, z_m), (0.0, -1.0, 0.0), radius_m)), clutter)


def centroid_errors(effects: ImagingEffects, seed: int, frames: int = 40) -> np.ndarray:
    camera = front_camera(effects)
    rng = np.random.default_rng(seed)
    detector = RedBlobDetector()
    errors = []
    for _ in range(frames):
        scene = jaw_scene(rng.uniform(-0.06, 0.06), rng.uniform(0.0, 0.06),
                          rng.uniform(0.003, 0.006), Clutter())
        frame = camera.render(scene, rng)
        detection = detector.detect(frame.image)
        assert detection.found, detection.reason
        truth = frame.truth.objects["marker"].centroid_px
        errors.append(np.subtract(detection.uv_px, truth))
    return np.asarray(errors)


def rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def test_centroid_error_under_0_2_px_rms_on_clean_frames():
    assert rms(centroid_errors(CLEAN, seed=1)) < 0.2


def test_centroid_error_under_0_5_px_rms_with_noise_and_blur():
    assert rms(centroid_errors(NOISY, seed=2)) < 0.5


def test_centroid_survives_jpeg_and_lighting_changes():
    assert rms(centroid_errors(HARSH, seed=3, frames=20)) < 0.5


def test_no_detection_without_red_even_with_orange_and_pink_clutter():
    camera = front_camera(NOISY)
    rng = np.random.default_rng(4)
    detector = RedBlobDetector()
    for _ in range(10):
        scene = Scene((Box("jaw", (0.0, 0.012, 0.03), (0.03, 0.02, 0.045), JAW_GREY_BGR),
                       Disc("orange", (0.02, 0.001, 0.03), (0, -1, 0), 0.006, ORANGE_BGR),
                       Disc("pink", (-0.02, 0.001, 0.03), (0, -1, 0), 0.006, PINK_BGR)),
                      Clutter(count=15, orange=4, pink=4))
        detection = detector.detect(camera.render(scene, rng).image)
        assert not detection.found
        assert detection.u_px is None and detection.v_px is None
        assert detection.confidence == 0.0 and detection.reason


def test_blank_frame_is_an_explicit_not_found():
    detection = RedBlobDetector().detect(np.full((480, 640, 3), 128, np.uint8))
    assert not detection.found and detection.reason == "no red pixels"
    with pytest.raises(ValueError, match="check `found` first"):
        _ = detection.uv_px


@pytest.mark.parametrize("hue", [2, 8, 172, 178])
def test_red_on_both_sides_of_hue_zero_is_found(hue):
    import cv2

    image = np.full((120, 160, 3), 100, np.uint8)
    colour = cv2.cvtColor(np.uint8([[[hue, 220, 200]]]), cv2.COLOR_HSV2BGR)[0, 0]
    cv2.circle(image, (80, 60), 12, tuple(int(c) for c in colour), -1)
    detection = RedBlobDetector().detect(image)
    assert detection.found
    assert abs(detection.u_px - 80) < 0.1 and abs(detection.v_px - 60) < 0.1


def test_rounder_bigger_blob_wins_and_confidence_reflects_a_rival():
    import cv2

    image = np.full((240, 320, 3), 100, np.uint8)
    cv2.circle(image, (100, 120), 15, (20, 20, 210), -1)
    lone = RedBlobDetector().detect(image)
    cv2.rectangle(image, (200, 118), (300, 124), (20, 20, 210), -1)  # a long thin red strip
    cv2.circle(image, (260, 60), 6, (20, 20, 210), -1)  # a smaller disc
    detection = RedBlobDetector().detect(image)
    assert abs(detection.u_px - 100) < 0.1 and abs(detection.v_px - 120) < 0.1
    assert lone.confidence > 0.9
    assert detection.confidence < lone.confidence


def test_tracker_uses_a_region_and_recovers_on_the_first_frame_back():
    camera = front_camera(NOISY)
    rng = np.random.default_rng(5)
    tracker = RedBlobTracker()
    positions = np.linspace(-0.04, 0.04, 12)
    visible = [True] * 5 + [False] * 3 + [True] * 4
    for x, shown in zip(positions, visible, strict=True):
        scene = jaw_scene(x, 0.03, 0.005, Clutter())
        if not shown:
            scene = Scene(scene.objects[:1], scene.clutter)  # marker covered
        frame = camera.render(scene, rng)
        detection = tracker.update(frame.image)
        assert detection.found == shown  # recovers on the very first frame it is back
        if shown:
            truth = frame.truth.objects["marker"].centroid_px
            assert np.hypot(*np.subtract(detection.uv_px, truth)) < 0.5
    # 4 ROI hits after the first find, 3 lost frames + 1 recovery need the full frame.
    assert tracker.roi_searches >= 7
    assert tracker.full_frame_searches == 1 + 3 + 1


def test_tracking_region_search_is_small():
    camera = front_camera()
    rng = np.random.default_rng(6)
    tracker = RedBlobTracker()
    for x in (0.0, 0.002):
        detection = tracker.update(camera.render(jaw_scene(x, 0.03, 0.005, None), rng).image)
    _, _, w, h = detection.searched_px
    assert w * h < 0.05 * 640 * 480


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hue_bands": ((170, 190),)}, "hue band"),
        ({"hue_bands": ((10, 0),)}, "hue band"),
        ({"hue_bands": ()}, "at least one"),
        ({"saturation_min": 300}, "saturation_min"),
        ({"min_area_px": 0}, "min_area_px"),
        ({"min_circularity": 1.5}, "min_circularity"),
        ({"search_downscale": 3}, "search_downscale"),
    ],
)
def test_bad_thresholds_are_refused_clearly(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DetectorConfig(**kwargs)


def test_config_is_frozen():
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        DetectorConfig().saturation_min = 3  # type: ignore[misc]


def test_edge_refinement_undoes_the_half_resolution_colour_of_a_webcam_frame():
    """JPEG's 4:2:0 chroma (as a webcam's MJPEG) moves a red mask's edges by where they fall on
    the two-pixel colour grid; the luma-read outline puts a block's centroid back on the
    renderer's exact silhouette centroid."""
    from stiffgrip.sim.world_cameras import world_block
    from stiffgrip.sim.world_file import random_world

    world = random_world(1)
    camera = world.stereo["stereo_left"].camera()
    camera.supersample = 2
    block = world_block(world)
    rng = np.random.default_rng(5)
    plain = RedBlobDetector(DetectorConfig(refine_edges=False))
    refined = RedBlobDetector()
    errors: dict[str, list[np.ndarray]] = {"plain": [], "refined": []}
    for shift_m in np.linspace(0.0, 0.004, 9):  # sub-pixel steps across the colour grid
        moved = Box(block.name, (block.centre_m[0] + shift_m, block.centre_m[1] + shift_m / 2,
                                 block.centre_m[2]), block.size_m)
        frame = camera.render(Scene((moved,)), rng)
        encoded = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1]
        image = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
        truth = frame.truth.objects[block.name].centroid_px
        for name, detector in (("plain", plain), ("refined", refined)):
            errors[name].append(np.subtract(detector.detect(image).uv_px, truth))
    plain_rms, refined_rms = rms(np.asarray(errors["plain"])), rms(np.asarray(errors["refined"]))
    assert refined_rms < 0.12, (plain_rms, refined_rms)
    assert refined_rms < plain_rms / 2, (plain_rms, refined_rms)
