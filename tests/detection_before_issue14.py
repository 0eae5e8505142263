"""The red-blob detector as it was before issue 14, frozen for comparison.

This is host/stiffgrip/vision/detection.py at commit 4f6e16c, unchanged but for this
paragraph. tests/test_vision_marker_surfaces.py and bench/marker_bench.py run it beside
the current detector on the same frames (hit rate, false detections, time per frame).
Nothing in the package imports it.

Original docstring: red blob detection, the jaw marker in the front camera and the target
in the stereo cameras.

Pipeline: HSV threshold with hue wrap-around (red straddles hue 0, so two bands), a small
opening and closing, connected components, each candidate scored by area times circularity
squared, a sub-pixel centroid from the blob's image moments, and a confidence in [0, 1].

Speed: a full-frame search first looks at a 2x area-averaged copy (a quarter of the pixels for
the colour conversion, the dominant cost), then measures the few best candidates at full
resolution in a small region; `RedBlobTracker` searches only a region around the last hit and
falls back to the full frame by itself after a loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

Roi = tuple[int, int, int, int]  # x, y, width, height in pixels


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds for the red detector. Hue is OpenCV's 0-179, saturation and value 0-255.

    Defaults suit a red sticker under office light on a C170: the two hue bands catch red on
    both sides of 0; the saturation floor rejects pink, skin and wood; the hue edges reject
    orange (hue about 15 and up) and magenta (below 170).
    """

    hue_bands: tuple[tuple[int, int], ...] = ((0, 10), (170, 179))
    saturation_min: int = 110
    value_min: int = 50
    min_area_px: int = 25  # a disc of 3 px radius; smaller blobs are seams and speckle
    max_area_px: int = 640 * 480 // 4
    min_circularity: float = 0.6  # 4 pi A / P^2: a disc ~0.9, a cube seen from above ~0.8
    morphology_kernel_px: int = 3  # opening then closing; 0 or 1 switches it off
    search_downscale: int = 2  # the full-frame search looks at a copy this many times smaller
    candidates: int = 3  # how many coarse candidates are measured at full resolution
    roi_scale: float = 2.5  # the tracking region is this many blob sizes across
    roi_margin_px: int = 10  # ... plus this margin on each side (covers motion between frames)

    def __post_init__(self) -> None:
        problems = []
        if not self.hue_bands:
            problems.append("hue_bands needs at least one (low, high) band")
        for band in self.hue_bands:
            if len(band) != 2 or not 0 <= band[0] <= band[1] <= 179:
                problems.append(f"hue band {band} must be (low, high) with 0 <= low <= high <= 179"
                                " (OpenCV hue; a band across 0 is written as two bands)")
        for name in ("saturation_min", "value_min"):
            if not 0 <= getattr(self, name) <= 255:
                problems.append(f"{name} must be 0-255, got {getattr(self, name)}")
        if self.min_area_px < 1 or self.max_area_px < self.min_area_px:
            problems.append("need 1 <= min_area_px <= max_area_px")
        if not 0.0 <= self.min_circularity <= 1.0:
            problems.append("min_circularity must be between 0 and 1")
        if self.morphology_kernel_px < 0:
            problems.append("morphology_kernel_px must be 0 or more")
        if self.search_downscale not in (1, 2, 4):
            problems.append("search_downscale must be 1, 2 or 4")
        if self.candidates < 1:
            problems.append("candidates must be 1 or more")
        if self.roi_scale < 1.0 or self.roi_margin_px < 0:
            problems.append("roi_scale must be >= 1 and roi_margin_px >= 0")
        if problems:
            raise ValueError("invalid detector configuration: " + "; ".join(problems))


@dataclass(frozen=True)
class Detection:
    """One detector result. When `found` is False, `u_px`/`v_px` are None, never a guess."""

    found: bool
    u_px: float | None = None
    v_px: float | None = None
    confidence: float = 0.0
    area_px: int = 0
    circularity: float = 0.0
    bbox_px: Roi | None = None
    searched_px: Roi | None = None  # the region that was searched
    reason: str = ""  # why nothing was found

    @property
    def uv_px(self) -> tuple[float, float]:
        if not self.found:
            raise ValueError(f"no blob was found ({self.reason}); check `found` first")
        return self.u_px, self.v_px  # type: ignore[return-value]

    def to_json(self) -> dict[str, object]:
        return {"found": self.found, "u": self.u_px, "v": self.v_px,
                "confidence": round(self.confidence, 4), "area_px": self.area_px}


def _not_found(reason: str, roi: Roi) -> Detection:
    return Detection(found=False, searched_px=roi, reason=reason)


class RedBlobDetector:
    """Finds the best red blob in a BGR image (uint8, height x width x 3)."""

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        self._bands = [(np.array([lo, self.config.saturation_min, self.config.value_min],
                                 np.uint8), np.array([hi, 255, 255], np.uint8))
                       for lo, hi in self.config.hue_bands]
        size = self.config.morphology_kernel_px
        self._kernel = (cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
                        if size > 1 else None)

    def red_mask(self, image_bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """255 where a pixel is red enough, before any clean-up."""
        hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, *self._bands[0])
        for lower, upper in self._bands[1:]:
            mask |= cv2.inRange(hsv, lower, upper)
        return mask

    def _clean(self, mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if self._kernel is None:
            return mask
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
        return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel)

    def detect(self, image_bgr: NDArray[np.uint8], roi: Roi | None = None) -> Detection:
        """The best red blob in `roi` (the whole image if None)."""
        height, width = image_bgr.shape[:2]
        if roi is not None:
            return self._measure(image_bgr, _clip_roi(roi, width, height))
        scale = self.config.search_downscale
        full = (0, 0, width, height)
        if scale == 1 or min(width, height) < 8 * scale:
            return self._measure(image_bgr, full)
        small = cv2.resize(image_bgr, (width // scale, height // scale),
                           interpolation=cv2.INTER_AREA)
        # The coarse mask only nominates regions; keep it permissive (no opening, which would
        # erase a small marker at half size) and let the full-resolution pass judge. Outer
        # contours, not connected components: on a 320x240 mask they cost ~60 us, not ~800 us.
        contours, _ = cv2.findContours(self.red_mask(small), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return _not_found("no red pixels", full)
        boxes = [cv2.boundingRect(c) for c in contours]
        min_coarse_area = max(1, self.config.min_area_px // (2 * scale * scale))
        boxes = sorted((b for b in boxes if b[2] * b[3] >= min_coarse_area),
                       key=lambda b: -b[2] * b[3])
        if not boxes:
            return _not_found("red pixels, but no blob of min_area_px", full)
        results = []
        for box in boxes[: self.config.candidates]:
            x, y, w, h = (v * scale for v in box)
            pad = 2 * scale + self.config.morphology_kernel_px
            results.append(self._measure(image_bgr, _clip_roi((x - pad, y - pad, w + 2 * pad,
                                                               h + 2 * pad), width, height)))
        found = [r for r in results if r.found]
        if not found:
            return _not_found(results[0].reason, full)
        best = max(found, key=_score)
        runner_up = max((_score(r) for r in found if r is not best), default=0.0)
        return self._finish(best, full, runner_up)

    def _measure(self, image_bgr: NDArray[np.uint8], roi: Roi) -> Detection:
        x0, y0, w, h = roi
        if w <= 0 or h <= 0:
            return _not_found("empty search region", roi)
        mask = self._clean(self.red_mask(image_bgr[y0:y0 + h, x0:x0 + w]))
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        config = self.config
        best: Detection | None = None
        runner_up = 0.0
        reason = "no red pixels" if count <= 1 else "no blob of min_area_px"
        for label in range(1, count):
            area = int(stats[label, cv2.CC_STAT_AREA])
            if area < config.min_area_px:
                continue
            if area > config.max_area_px:
                reason = "red area larger than max_area_px"
                continue
            bx, by, bw, bh = (int(v) for v in stats[label, :4])
            circularity = _circularity(labels[by:by + bh, bx:bx + bw] == label, area)
            if circularity < config.min_circularity:
                reason = f"best red blob not round enough (circularity {circularity:.2f})"
                continue
            # Connected-component centroids are the blob's first image moments over its
            # pixels (m10/m00, m01/m00): sub-pixel, and unbiased for a symmetric blob.
            cu, cv = centroids[label]
            candidate = Detection(True, float(cu) + x0, float(cv) + y0, 0.0, area, circularity,
                                  (bx + x0, by + y0, bw, bh), roi)
            if best is None or _score(candidate) > _score(best):
                runner_up = _score(best) if best is not None else runner_up
                best = candidate
            else:
                runner_up = max(runner_up, _score(candidate))
        if best is None:
            return _not_found(reason, roi)
        return self._finish(best, roi, runner_up)

    def _finish(self, best: Detection, roi: Roi, runner_up: float) -> Detection:
        """Attach the confidence: roundness x size x uniqueness, each in [0, 1]. A blob that is
        round, at least 4x min_area_px, and clearly better than any other red blob scores 1;
        an equally good rival halves it."""
        roundness = min(1.0, best.circularity / 0.8)
        size = min(1.0, best.area_px / (4.0 * self.config.min_area_px))
        uniqueness = 1.0 - 0.5 * min(1.0, runner_up / max(_score(best), 1e-9))
        return Detection(True, best.u_px, best.v_px, roundness * size * uniqueness,
                         best.area_px, best.circularity, best.bbox_px, roi)


def _score(detection: Detection) -> float:
    return detection.area_px * detection.circularity**2


def _circularity(blob: NDArray[np.bool_], area: int) -> float:
    """4 pi A / P^2 of the blob's outer outline (1 for a disc; about 0.78 for a square)."""
    contours, _ = cv2.findContours(blob.view(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    perimeter = sum(cv2.arcLength(c, True) for c in contours)
    # The outline runs through boundary pixel centres, so it misses half a pixel all round;
    # add that back (pi pixels for a closed convex outline) or small discs look un-round.
    perimeter += np.pi
    return float(min(1.0, 4.0 * np.pi * area / perimeter**2))


def _clip_roi(roi: Roi, width: int, height: int) -> Roi:
    x, y, w, h = (round(v) for v in roi)
    x0, y0 = max(0, x), max(0, y)
    x1, y1 = min(width, x + w), min(height, y + h)
    return x0, y0, max(0, x1 - x0), max(0, y1 - y0)


class RedBlobTracker:
    """Frame-to-frame tracking: search a region around the last blob; on a miss, or when the
    blob reaches the region's edge, search the full frame in the same call, so tracking comes
    back by itself on the first frame the blob is visible again."""

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.detector = RedBlobDetector(config)
        self._last: Detection | None = None
        self.full_frame_searches = 0
        self.roi_searches = 0

    def reset(self) -> None:
        self._last = None

    def update(self, image_bgr: NDArray[np.uint8]) -> Detection:
        height, width = image_bgr.shape[:2]
        if self._last is not None:
            self.roi_searches += 1
            roi = _clip_roi(self._roi_around(self._last), width, height)
            detection = self.detector.detect(image_bgr, roi)
            if detection.found and not _touches_edge(detection.bbox_px, roi, width, height):
                self._last = detection
                return detection
        self.full_frame_searches += 1
        detection = self.detector.detect(image_bgr)
        self._last = detection if detection.found else None
        return detection

    def _roi_around(self, last: Detection) -> Roi:
        config = self.detector.config
        _, _, bw, bh = last.bbox_px  # type: ignore[misc]
        size = max(bw, bh) * config.roi_scale + 2 * config.roi_margin_px
        return (int(last.u_px - size / 2), int(last.v_px - size / 2),  # type: ignore[operator]
                int(size) + 1, int(size) + 1)


def _touches_edge(bbox: Roi | None, roi: Roi, width: int, height: int) -> bool:
    """True when the blob reaches a side of the region that is not also the image border."""
    bx, by, bw, bh = bbox  # type: ignore[misc]
    x, y, w, h = roi
    return ((bx <= x and x > 0) or (by <= y and y > 0)
            or (bx + bw >= x + w and x + w < width) or (by + bh >= y + h and y + h < height))
