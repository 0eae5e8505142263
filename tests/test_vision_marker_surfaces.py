"""The red marker on reddish and pink surfaces and among large reddish regions (issue 14).

The seeded scene set is tests/marker_scenes.py's; the detector as it was before issue 14 is
tests/detection_before_issue14.py, run on the same frames for the false-detection comparison.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import detection_before_issue14 as before
from marker_scenes import (
    NEGATIVE_KINDS,
    POSITIVE_KINDS,
    SURFACES,
    MarkerCase,
    negative_cases,
    positive_cases,
)
from stiffgrip.vision import DetectorConfig, RedBlobDetector, RedBlobTracker

HIT_PX = 2.0
MARKER_BGR = (30, 25, 200)  # the renderer's RED_BGR: OpenCV hue 179, saturation 223


@pytest.fixture(scope="module")
def positives() -> list[MarkerCase]:
    return list(positive_cases(per_kind=14, seed=20))


@pytest.fixture(scope="module")
def negatives() -> list[MarkerCase]:
    return list(negative_cases(per_kind=12, seed=21))


def is_hit(detector: RedBlobDetector, case: MarkerCase) -> bool:
    found = detector.detect(case.image)
    return found.found and bool(np.hypot(found.u_px - case.truth_px[0],
                                         found.v_px - case.truth_px[1]) <= HIT_PX)


def test_the_marker_is_found_on_reddish_and_pink_surfaces(positives):
    detector = RedBlobDetector()
    hits = {kind: [is_hit(detector, c) for c in positives if c.kind == kind]
            for kind in POSITIVE_KINDS}
    rate = sum(map(sum, hits.values())) / len(positives)
    assert rate >= 0.95, {kind: f"{sum(h)}/{len(h)}" for kind, h in hits.items()}
    for kind, kind_hits in hits.items():  # no surface kind is left behind
        assert np.mean(kind_hits) >= 0.75, (kind, f"{sum(kind_hits)}/{len(kind_hits)}")


def test_the_marker_set_was_hard_for_the_old_detector(positives):
    """The set shows issue 14: the detector before it misses most of these markers."""
    old = before.RedBlobDetector()
    rate = np.mean([is_hit(old, c) for c in positives])  # type: ignore[arg-type]
    new = np.mean([is_hit(RedBlobDetector(), c) for c in positives])
    assert rate < 0.6 < new


def test_no_more_false_detections_than_before_on_marker_free_scenes(negatives):
    new, old = RedBlobDetector(), before.RedBlobDetector()
    found_new = {k: sum(new.detect(c.image).found for c in negatives if c.kind == k)
                 for k in NEGATIVE_KINDS}
    found_old = {k: sum(old.detect(c.image).found for c in negatives if c.kind == k)
                 for k in NEGATIVE_KINDS}
    assert sum(found_new.values()) <= sum(found_old.values()), (found_new, found_old)


def test_centroids_on_hard_surfaces_stay_sub_pixel(positives):
    detector = RedBlobDetector()
    errors = []
    for case in positives:
        found = detector.detect(case.image)
        if found.found:
            error = np.hypot(found.u_px - case.truth_px[0], found.v_px - case.truth_px[1])
            if error <= HIT_PX:
                errors.append(error)
    assert np.sqrt(np.mean(np.square(errors))) < 0.4


def flat(colour: tuple[int, int, int], size: tuple[int, int] = (240, 320)) -> np.ndarray:
    image = np.empty((*size, 3), np.uint8)
    image[:] = colour
    return image


def noisy(image: np.ndarray, seed: int) -> np.ndarray:
    noise = np.random.default_rng(seed).normal(0.0, 3.0, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("surface", [SURFACES["salmon"][0], SURFACES["orange_red"][1],
                                     SURFACES["wood"][2], SURFACES["skin"][3]])
def test_a_surface_that_passes_the_red_threshold_is_not_a_marker(surface):
    image = noisy(flat(surface), seed=1)
    detector = RedBlobDetector()
    assert np.mean(detector.red_mask(image) > 0) > 0.9  # red by the HSV threshold alone
    found = detector.detect(image)
    assert not found.found
    assert "standing out from their surroundings" in found.reason


@pytest.mark.parametrize("surface", [SURFACES["salmon"][0], SURFACES["orange_red"][1],
                                     SURFACES["pink"][0], SURFACES["magenta"][1]])
def test_a_marker_on_a_red_or_pink_surface_is_found(surface):
    image = flat(surface)
    cv2.circle(image, (200, 100), 8, MARKER_BGR, -1)
    image = noisy(image, seed=2)
    found = RedBlobDetector().detect(image)
    assert found.found, found.reason
    assert abs(found.u_px - 200) < 0.3 and abs(found.v_px - 100) < 0.3


def test_a_marker_inside_a_red_patch_is_found_not_the_patch():
    image = flat((110, 112, 108))
    cv2.rectangle(image, (60, 50), (220, 190), SURFACES["orange_red"][0], -1)
    cv2.circle(image, (75, 70), 8, MARKER_BGR, -1)  # near the patch's corner
    found = RedBlobDetector().detect(noisy(image, seed=3))
    assert found.found, found.reason
    assert abs(found.u_px - 75) < 0.3 and abs(found.v_px - 70) < 0.3


def test_the_reddest_blob_wins_over_a_bigger_paler_one():
    image = flat((110, 112, 108))
    cv2.circle(image, (230, 120), 40, SURFACES["salmon"][2], -1)  # coral, hue 8
    cv2.circle(image, (80, 120), 8, MARKER_BGR, -1)
    detector = RedBlobDetector()
    found = detector.detect(noisy(image, seed=4))
    assert abs(found.u_px - 80) < 0.3 and abs(found.v_px - 120) < 0.3
    # A rival too pale to compete does not halve the confidence either.
    assert found.confidence > 0.9
    everything = RedBlobDetector(DetectorConfig(rival_redness_ratio=0.0)).detect(
        noisy(image, seed=4))
    assert abs(everything.u_px - 230) < 0.5  # without the redness rule the bigger disc wins


def test_the_tracker_follows_the_marker_over_a_salmon_surface():
    tracker = RedBlobTracker()
    for step in range(8):
        image = flat(SURFACES["salmon"][0])
        cv2.circle(image, (100 + 6 * step, 120), 8, MARKER_BGR, -1)
        found = tracker.update(noisy(image, seed=10 + step))
        assert found.found, found.reason
        assert abs(found.u_px - (100 + 6 * step)) < 0.3
    assert tracker.full_frame_searches == 1 and tracker.roi_searches == 7


def test_redness_peaks_at_the_bands_centre_and_fades_outside():
    detector = RedBlobDetector()
    hues = np.array([[[0, 255, 255], [5, 255, 255], [10, 255, 255], [15, 255, 255],
                      [20, 255, 255], [175, 255, 255], [160, 255, 255], [0, 128, 255]]],
                    np.uint8)
    redness = detector.redness(cv2.cvtColor(hues, cv2.COLOR_HSV2BGR))[0]
    assert redness[0] == 255
    assert redness[0] > redness[1] > redness[2] > redness[3] > redness[4] == 0
    assert abs(int(redness[5]) - int(redness[1])) <= 3  # symmetric about hue 0
    assert redness[6] == 0  # pink is out of reach
    assert abs(int(redness[7]) - 128) <= 2  # proportional to saturation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"contrast_min": 300}, "contrast_min"),
        ({"background_px": 1}, "background_px"),
        ({"rival_redness_ratio": 1.5}, "rival_redness_ratio"),
    ],
)
def test_bad_contrast_settings_are_refused_clearly(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DetectorConfig(**kwargs)
