"""The red-marker detector on pink, magenta, salmon, orange-red, wood and skin surfaces and among
large reddish regions (issue 14): this tree's detector beside the one before issue 14.

    .venv/bin/python bench/marker_bench.py [--per-kind 40] [--negatives-per-kind 30]
                                           [--repeats 10]

The scenes are tests/marker_scenes.py's (seeded). "before" is the detector as it was before
issue 14 (tests/detection_before_issue14.py, a frozen copy), "after" is this tree's; both run on
the very same frames. Prints JSON lines:
  hits       per positive kind: frames whose detection lies within 2 px of the marker's truth,
             frames found elsewhere (wrong), missed; and the centroid RMS over the hits
  false      per negative kind: marker-free frames where a blob was reported
  timing     ms per 640x480 frame: the full-frame search on the positive frames and on
             vision_bench's sweep of the jaw marker over clutter, and the tracker's steady-state
             region search on that sweep; best of repeats, before and after interleaved
  summary    before/after side by side
cv2.setNumThreads(1); times are CPU time of this process (time.process_time), so that other
programs on a busy machine disturb them less; they are for one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
import detection_before_issue14 as before  # noqa: E402  (the tests' frozen copy)
from marker_scenes import (  # noqa: E402  (the tests' scene set)
    NEGATIVE_KINDS,
    POSITIVE_KINDS,
    MarkerCase,
    negative_cases,
    positive_cases,
)
from stiffgrip.vision import detection as current  # noqa: E402
from stiffgrip.vision.synthetic import (  # noqa: E402
    JAW_GREY_BGR,
    Box,
    Clutter,
    Disc,
    ImagingEffects,
    Scene,
)
from stiffgrip.vision.synthetic_rig import front_camera  # noqa: E402

HIT_PX = 2.0


def score_hits(detect: Callable, cases: Sequence[MarkerCase]) -> dict[str, object]:
    rows: dict[str, object] = {}
    errors_all = []
    for kind in POSITIVE_KINDS:
        chosen = [c for c in cases if c.kind == kind]
        hits = wrong = 0
        errors = []
        for case in chosen:
            found = detect(case.image)
            if not found.found:
                continue
            error = float(np.hypot(found.u_px - case.truth_px[0], found.v_px - case.truth_px[1]))
            if error <= HIT_PX:
                hits += 1
                errors.append(error)
            else:
                wrong += 1
        errors_all += errors
        rows[kind] = {"frames": len(chosen), "hits": hits, "wrong": wrong,
                      "missed": len(chosen) - hits - wrong,
                      "rms_px": round(float(np.sqrt(np.mean(np.square(errors)))), 3)
                      if errors else None}
    hits = sum(row["hits"] for row in rows.values())  # type: ignore[index]
    rows["all"] = {"frames": len(cases), "hits": hits, "hit_rate": round(hits / len(cases), 4),
                   "rms_px": round(float(np.sqrt(np.mean(np.square(errors_all)))), 3)}
    return rows


def score_false(detect: Callable, cases: Sequence[MarkerCase]) -> dict[str, int]:
    counts = {kind: sum(detect(c.image).found for c in cases if c.kind == kind)
              for kind in NEGATIVE_KINDS}
    counts["all"] = sum(counts.values())
    return counts


def jaw_sweep(count: int) -> list[np.ndarray]:
    """vision_bench's sweep: the jaw marker moving about 1 mm a frame over clutter."""
    rng = np.random.default_rng(7)
    camera = front_camera(ImagingEffects(noise_sigma_dn=3.0, blur_sigma_px=0.8))
    images = []
    for x in np.linspace(-0.03, 0.03, count):
        scene = Scene((Box("jaw", (x, 0.012, 0.03), (0.03, 0.02, 0.045), JAW_GREY_BGR),
                       Disc("marker", (x, 0.0015, 0.03), (0, -1, 0), 0.005)), Clutter())
        images.append(camera.render(scene, rng).image)
    return images


def cpu_ms_per_frame(call: Callable[[np.ndarray], object], frames: Sequence[np.ndarray]) -> float:
    start = time.process_time()
    for image in frames:
        call(image)
    return 1e3 * (time.process_time() - start) / len(frames)


def timing(modules: dict[str, types.ModuleType], full_frames: Sequence[np.ndarray],
           sweep: Sequence[np.ndarray], repeats: int) -> dict[str, dict[str, float]]:
    """Best of `repeats` per detector and path; the detectors take turns in every repeat, so
    a busy spell on the machine hits both."""
    best = {name: {"full_frame_ms": np.inf, "full_frame_sweep_ms": np.inf,
                   "tracked_roi_ms": np.inf} for name in modules}
    for _ in range(repeats):
        for name, module in modules.items():
            detector = module.RedBlobDetector()
            tracker = module.RedBlobTracker()
            tracker.update(sweep[0])  # acquire once, untimed; the steady state is timed
            for key, (call, frames) in (("full_frame_ms", (detector.detect, full_frames)),
                                        ("full_frame_sweep_ms", (detector.detect, sweep)),
                                        ("tracked_roi_ms", (tracker.update, sweep))):
                best[name][key] = min(best[name][key], cpu_ms_per_frame(call, frames))
    return {name: {key: round(value, 4) for key, value in times.items()}
            for name, times in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-kind", type=int, default=40)
    parser.add_argument("--negatives-per-kind", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    positives = list(positive_cases(args.per_kind, seed=14))
    negatives = list(negative_cases(args.negatives_per_kind, seed=15))
    modules = {"before": before, "after": current}
    summary: dict[str, dict[str, object]] = {}
    for name, module in modules.items():
        detector = module.RedBlobDetector()
        hits = score_hits(detector.detect, positives)
        false = score_false(detector.detect, negatives)
        print(json.dumps({"bench": "marker", "detector": name, "hits": hits}))
        print(json.dumps({"bench": "marker", "detector": name, "false": false}))
        summary[name] = {"hit_rate": hits["all"]["hit_rate"],  # type: ignore[index]
                         "false_detections": false["all"]}
    times = timing(modules, [c.image for c in positives], jaw_sweep(60), args.repeats)
    for name in modules:
        print(json.dumps({"bench": "marker", "detector": name, "timing": times[name]}))
        summary[name].update(times[name])
    print(json.dumps({"bench": "marker", "summary": True, "positives": len(positives),
                      "negatives": len(negatives), "threads": cv2.getNumThreads(),
                      **summary}))


if __name__ == "__main__":
    main()
