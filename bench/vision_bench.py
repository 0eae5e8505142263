"""Red-marker detection speed on one core at 640x480, side by side with a naive baseline.

    .venv/bin/python bench/vision_bench.py [--frames 60] [--repeats 5]

Renders a sweep of the jaw marker in front of a cluttered background (with sensor noise and
blur), then times on the same frames, best of `repeats`:
  full_frame   RedBlobDetector.detect(image): the coarse-to-fine full-frame search
  roi_tracking RedBlobTracker.update(image) in steady state (region search)
  naive        full-frame HSV, two inRange bands, findContours, largest contour, moments
Prints one JSON line per method (fps, ms per frame, centroid RMS error against the renderer's
truth), the false detections of each on marker-free frames full of orange and pink
distractors, and a final line with the targets (full frame >= 10 x 30 fps, tracking >= 1000 fps)
and the ratios to the naive baseline. cv2.setNumThreads(1): figures are for one core.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import cv2
import numpy as np

from stiffgrip.vision import RedBlobDetector, RedBlobTracker
from stiffgrip.vision.synthetic import JAW_GREY_BGR, Box, Clutter, Disc, ImagingEffects, Scene
from stiffgrip.vision.synthetic_rig import front_camera

CAMERA_FPS = 30.0
LOWER_RED = ((0, 110, 50), (10, 255, 255))
UPPER_RED = ((170, 110, 50), (179, 255, 255))


def naive_detect(image: np.ndarray) -> tuple[float, float] | None:
    """What a first attempt looks like: threshold everything, take the biggest contour."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, *map(np.array, LOWER_RED)) | cv2.inRange(hsv, *map(np.array,
                                                                              UPPER_RED))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    moments = cv2.moments(max(contours, key=cv2.contourArea))
    if moments["m00"] == 0:
        return None
    return moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]


def render_sweep(count: int) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
    rng = np.random.default_rng(7)
    camera = front_camera(ImagingEffects(noise_sigma_dn=3.0, blur_sigma_px=0.8))
    images, truths = [], []
    for x in np.linspace(-0.03, 0.03, count):  # about 1 mm of jaw travel per frame
        scene = Scene((Box("jaw", (x, 0.012, 0.03), (0.03, 0.02, 0.045), JAW_GREY_BGR),
                       Disc("marker", (x, 0.0015, 0.03), (0, -1, 0), 0.005)), Clutter())
        frame = camera.render(scene, rng)
        images.append(frame.image)
        truths.append(frame.truth.objects["marker"].centroid_px)
    return images, truths


def render_marker_free(count: int) -> list[np.ndarray]:
    """The jaw without its marker, among orange and pink distractors (which can touch)."""
    rng = np.random.default_rng(8)
    camera = front_camera(ImagingEffects(noise_sigma_dn=3.0, blur_sigma_px=0.8))
    scene = Scene((Box("jaw", (0.0, 0.012, 0.03), (0.03, 0.02, 0.045), JAW_GREY_BGR),),
                  Clutter(count=15, orange=5, pink=5))
    return [camera.render(scene, rng).image for _ in range(count)]


def best_time(run: Callable[[], list], repeats: int) -> tuple[float, list]:
    best, results = float("inf"), []
    for _ in range(repeats):
        start = time.perf_counter()
        results = run()
        best = min(best, time.perf_counter() - start)
    return best, results


def rms_error(results: list, truths: list) -> float | None:
    errors = [np.subtract(r, t) for r, t in zip(results, truths, strict=True) if r is not None]
    if not errors:
        return None
    return round(float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1)))), 4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    images, truths = render_sweep(args.frames)
    detector = RedBlobDetector()

    def full_frame() -> list:
        return [d.uv_px if d.found else None for d in map(detector.detect, images)]

    def tracking() -> list:
        tracker = RedBlobTracker()
        tracker.update(images[0])  # acquire once; steady state is what we time
        return [d.uv_px if d.found else None for d in map(tracker.update, images)]

    def naive() -> list:
        return [naive_detect(image) for image in images]

    figures = {}
    for name, run in (("full_frame", full_frame), ("roi_tracking", tracking), ("naive", naive)):
        seconds, results = best_time(run, args.repeats)
        fps = len(images) / seconds
        figures[name] = fps
        print(json.dumps({"bench": "vision", "method": name, "frames": len(images),
                          "fps": round(fps, 1), "ms_per_frame": round(1e3 / fps, 4),
                          "found": sum(r is not None for r in results),
                          "centroid_rms_px": rms_error(results, truths)}))
    marker_free = render_marker_free(args.frames)
    print(json.dumps({
        "bench": "vision", "method": "false_positives_on_marker_free_frames",
        "frames": len(marker_free),
        "full_frame": sum(detector.detect(image).found for image in marker_free),
        "naive": sum(naive_detect(image) is not None for image in marker_free)}))
    print(json.dumps({
        "bench": "vision", "summary": True, "threads": cv2.getNumThreads(),
        "full_frame_target_fps": 10 * CAMERA_FPS,
        "full_frame_ok": figures["full_frame"] >= 10 * CAMERA_FPS,
        "roi_tracking_target_fps": 1000.0, "roi_tracking_ok": figures["roi_tracking"] >= 1000,
        "full_frame_vs_naive": round(figures["full_frame"] / figures["naive"], 2),
        "roi_tracking_vs_naive": round(figures["roi_tracking"] / figures["naive"], 2),
        "full_frame_x_camera_rate": round(figures["full_frame"] / CAMERA_FPS, 1),
    }))


if __name__ == "__main__":
    main()
