"""Red blob detection: the jaw marker in the front camera and the target in the stereo cameras.

Pipeline:
1. HSV threshold with hue wrap-around (red straddles hue 0, so two bands).
2. Contrast with the surroundings, in two colour measures: redness (how close the hue is to the
   bands' centre, times saturation) and tint (which side of red the hue leans to, orange or
   magenta, times saturation). A red pixel counts where it is redder than its surroundings, or
   of a truer red and another tint (a crimson sticker on an orange-red surface). So a red
   surface is its own surroundings and drops out, and a marker on a salmon, pink or orange-red
   surface, or among large reddish regions, stands out.
3. A small opening and closing, then connected components: each blob's area, circularity and
   core redness. A large blob is searched again against its own colour; one with a marker in
   it is that marker's surroundings, not a rival.
4. Among the blobs nearly as red as the reddest, the biggest and roundest (area times
   circularity squared) wins; a sub-pixel centroid, its outline's pixels counted by their
   share of the blob as the full-resolution luma tells it (`vision.subpixel`), and a
   confidence in [0, 1].

Speed: a full-frame search first looks at a 2x area-averaged copy (a quarter of the pixels for
the colour conversion, the dominant cost), then measures the best few candidates, ranked by
redness and size, at full resolution in a small region; `RedBlobTracker` searches only a region
around the last hit and falls back to the full frame by itself after a loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .subpixel import edge_refined_centroid

Roi = tuple[int, int, int, int]  # x, y, width, height in pixels
HUE_FALLOFF = 5  # OpenCV hues beyond the bands' edges over which redness fades to zero
SPARSE_RED_FRACTION = 0.02  # below this share of red pixels the coarse contrast map is skipped
NEST_AREA = 8  # blobs of this many min_area_px or more are searched for a redder blob inside


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds for the red detector. Hue is OpenCV's 0-179; saturation, value, redness,
    tint and contrast are 0-255 (redness and tint are saturation, weighted by hue).

    Defaults suit a red sticker under office light on a C170: the two hue bands catch red on
    both sides of 0; the saturation floor rejects pale pink, skin and light wood; the hue edges
    reject orange (hue about 15 and up) and magenta (below 170). Surfaces that pass those
    thresholds anyway (salmon, orange-red, red-brown wood, dark skin) are told apart by
    contrast: a blob must stand out from its surroundings by `contrast_min`.
    """

    hue_bands: tuple[tuple[int, int], ...] = ((0, 10), (170, 179))
    saturation_min: int = 110
    value_min: int = 50
    min_area_px: int = 25  # a disc of 3 px radius; smaller blobs are seams and speckle
    max_area_px: int = 640 * 480 // 4
    min_circularity: float = 0.6  # 4 pi A / P^2: a disc ~0.9, a cube seen from above ~0.8
    morphology_kernel_px: int = 3  # opening then closing; 0 or 1 switches it off
    search_downscale: int = 2  # the full-frame search looks at a copy this many times smaller
    candidates: int = 6  # how many coarse candidates are measured at full resolution
    roi_scale: float = 2.5  # the tracking region is this many blob sizes across
    roi_margin_px: int = 10  # ... plus this margin on each side (covers motion between frames)
    # How much redder than its surroundings a blob must be, or how much further its tint
    # (pixels: half of it). 40 is 2-4 noise sigmas of either measure on skin, wood or salmon
    # with 4 grey levels of sensor noise; a red sticker has 60-90 of redness over salmon and
    # orange-red, and 50-80 of tint over orange-red.
    contrast_min: int = 40
    background_px: int = 61  # the full-frame search's surroundings: a window this wide
    # A blob less red than this fraction of the reddest blob's redness cannot win, however
    # big: a salmon or tomato-red object beside the marker is bigger but paler.
    rival_redness_ratio: float = 0.85
    # The centroid with the outline's pixels read through the luma (`vision.subpixel`);
    # False: the red mask's own centroid.
    refine_edges: bool = True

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
        if not 0 <= self.contrast_min <= 255:
            problems.append(f"contrast_min must be 0-255, got {self.contrast_min}")
        if self.background_px < 3:
            problems.append("background_px must be 3 or more (a window several blobs wide)")
        if not 0.0 <= self.rival_redness_ratio <= 1.0:
            problems.append("rival_redness_ratio must be between 0 and 1")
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
    redness: float = 0.0  # the blob's core's mean redness (0-255), see `RedBlobDetector.redness`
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
        self._hue_weight = _hue_weights(self.config.hue_bands)
        self._tint_sine = _tint_sines(self._hue_weight)
        # The least redness a pixel passing the HSV threshold can have: surroundings below
        # it minus the pixel contrast cannot exclude any red pixel.
        in_bands = np.zeros(256, bool)
        for low, high in self.config.hue_bands:
            in_bands[low:high + 1] = True
        self._least_red_redness = (int(self._hue_weight[in_bands].min())
                                   * self.config.saturation_min // 255)
        size = self.config.morphology_kernel_px
        self._kernel = (cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
                        if size > 1 else None)
        self._core_kernel = np.ones((3, 3), np.uint8)

    def red_mask(self, image_bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """255 where a pixel is red enough, before any clean-up or contrast test."""
        return self._threshold(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV))

    def redness(self, image_bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """0-255 per pixel: the hue's closeness to the bands' centre times the saturation."""
        return self._colours(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)).redness

    def _threshold(self, hsv: NDArray[np.uint8]) -> NDArray[np.uint8]:
        mask = cv2.inRange(hsv, *self._bands[0])
        for lower, upper in self._bands[1:]:
            mask |= cv2.inRange(hsv, lower, upper)
        return mask

    def _colours(self, hsv: NDArray[np.uint8]) -> _Colours:
        hue, saturation, _ = cv2.split(hsv)
        return _Colours(hue, saturation, self._hue_weight, self._tint_sine)

    def _clean(self, mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if self._kernel is None:
            return mask
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
        return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel)

    def detect(self, image_bgr: NDArray[np.uint8], roi: Roi | None = None) -> Detection:
        """The best red blob in `roi` (the whole image if None)."""
        height, width = image_bgr.shape[:2]
        if roi is not None:
            # A region a few blob sizes across, as the tracker's: its ring is the blob's own
            # surroundings, so the nested search (for a marker inside a large red patch) is
            # left to the full-frame search.
            return self._measure(image_bgr, _clip_roi(roi, width, height), nest=False)
        scale = self.config.search_downscale
        full = (0, 0, width, height)
        if scale == 1 or min(width, height) < 8 * scale:
            return self._measure(image_bgr, full, nest=True)
        small = cv2.resize(image_bgr, (width // scale, height // scale),
                           interpolation=cv2.INTER_AREA)
        boxes, reason = self._coarse_candidates(small)
        if not boxes:
            return _not_found(reason, full)
        blobs: list[Detection] = []
        for box in boxes:
            x, y, w, h = (v * scale for v in box)
            # The surroundings ring lies outside the blob's box plus the clean-up's reach.
            ring = max(3, max(w, h) // 4)
            pad = 2 * scale + self.config.morphology_kernel_px + ring
            region = _clip_roi((x - pad, y - pad, w + 2 * pad, h + 2 * pad), width, height)
            found, reason = self._blobs(image_bgr, region, ring, nest=True)
            blobs += found
        if not blobs:
            return _not_found(reason, full)
        return self._choose(blobs, full)

    def _coarse_candidates(self, small: NDArray[np.uint8]) -> tuple[list[Roi], str]:
        """Boxes (in `small`'s pixels) of the most promising red regions, best first."""
        config = self.config
        scale = config.search_downscale
        hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
        red = self._threshold(hsv)
        red_pixels = cv2.countNonZero(red)
        if red_pixels == 0:
            return [], "no red pixels"
        colours = None
        nominated = red
        if red_pixels > SPARSE_RED_FRACTION * red.size:
            # Surroundings: a box mean over a window several markers wide. The marker itself
            # adds only a few percent to it; a red surface is its own surroundings and drops
            # out. With red this sparse, every red blob is an island in non-red surroundings,
            # so the maps are skipped (they cost about 0.4 ms).
            colours = self._colours(hsv)
            window = (max(3, config.background_px // scale) | 1,) * 2
            nominated = _stands_out(
                red, colours.redness, colours.tint,
                cv2.blur(colours.redness, window, borderType=cv2.BORDER_REFLECT),
                cv2.blur(colours.tint, window, borderType=cv2.BORDER_REFLECT),
                config.contrast_min)
        # The coarse mask only nominates regions; keep it permissive (no opening, which would
        # erase a small marker at half size) and let the full-resolution pass judge.
        # Contours, not connected components: on a 320x240 mask they cost ~60 us, not ~800 us.
        # Two levels (CCOMP), not external only: a marker inside a red patch stands out from
        # the patch, but lies in the hole of the patch's own edge band.
        contours, hierarchy = cv2.findContours(nominated, cv2.RETR_CCOMP,
                                               cv2.CHAIN_APPROX_SIMPLE)
        min_coarse_area = max(1, config.min_area_px // (2 * scale * scale))
        boxes = [box for box, links in zip(map(cv2.boundingRect, contours),
                                           hierarchy[0] if contours else [], strict=True)
                 if links[3] < 0 and box[2] * box[3] >= min_coarse_area]
        if not boxes:
            return [], ("red pixels, but none standing out from their surroundings" if not contours
                        else "red pixels, but no blob of min_area_px")
        if len(boxes) <= config.candidates:
            return boxes, ""
        # Too many to measure them all: redness first; size counts only up to a blob worth
        # full confidence (4 min_area_px), so a big pale patch does not outrank the marker.
        redness = (colours or self._colours(hsv)).redness
        full_size = 4 * config.min_area_px // (scale * scale)
        ranked = []
        for x, y, w, h in boxes:
            inside = nominated[y:y + h, x:x + w]
            ranked.append((cv2.mean(redness[y:y + h, x:x + w], inside)[0]
                           * min(cv2.countNonZero(inside), full_size), (x, y, w, h)))
        ranked.sort(key=lambda entry: -entry[0])
        return [box for _, box in ranked[: config.candidates]], ""

    def _measure(self, image_bgr: NDArray[np.uint8], roi: Roi, nest: bool) -> Detection:
        _, _, w, h = roi
        blobs, reason = self._blobs(image_bgr, roi, max(2, min(w, h) // 8), nest)
        if not blobs:
            return _not_found(reason, roi)
        return self._choose(blobs, roi)

    def _blobs(self, image_bgr: NDArray[np.uint8], roi: Roi, ring_px: int,
               nest: bool) -> tuple[list[Detection], str]:
        """Every acceptable blob in `roi` at full resolution, or none and why. The surroundings
        are the `ring_px` wide frame of the region."""
        x0, y0, w, h = roi
        if w <= 0 or h <= 0:
            return [], "empty search region"
        hsv = cv2.cvtColor(image_bgr[y0:y0 + h, x0:x0 + w], cv2.COLOR_BGR2HSV)
        red = self._threshold(hsv)
        if not red.any():
            return [], "no red pixels"
        colours = self._colours(hsv)
        surroundings = _Surroundings(colours, _frame(h, w, ring_px), self.config.contrast_min)
        return self._components(image_bgr, red, colours, surroundings, (x0, y0), roi, nest)

    def _components(self, image_bgr: NDArray[np.uint8], red: NDArray[np.uint8],
                    colours: _Colours, surroundings: _Surroundings, origin: tuple[int, int],
                    roi: Roi, nest: bool) -> tuple[list[Detection], str]:
        """The blobs of `red` (whose top left pixel is `origin` in image_bgr) that stand out
        from `surroundings`. With `nest`, a large blob is searched again against itself, for a
        marker inside a red patch."""
        config = self.config
        x0, y0 = origin
        # Hysteresis: a pixel needs half the contrast, the blob's core all of it; a marker
        # barely different from a tomato-red surface stays whole instead of falling apart.
        # Around grey, every red pixel is that much redder: the test (and the tint) is skipped,
        # the tracker's usual case.
        pixel_contrast = (config.contrast_min + 1) // 2
        if surroundings.level + pixel_contrast > self._least_red_redness:
            red = _stands_out(red, colours.redness, colours.tint, surroundings.level,
                              surroundings.tint, pixel_contrast)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(self._clean(red),
                                                                           connectivity=8)
        reason = ("red pixels, but none standing out from their surroundings" if count <= 1
                  else "no blob of min_area_px")
        blobs = []
        for label in range(1, count):
            area = int(stats[label, cv2.CC_STAT_AREA])
            if area < config.min_area_px:
                continue
            bx, by, bw, bh = (int(v) for v in stats[label, :4])
            window = slice(by, by + bh), slice(bx, bx + bw)
            blob = (labels[window] == label).view(np.uint8)
            # A blob's colour is measured over its core (the blob eroded once): its
            # anti-aliased rim would otherwise make a small marker look paler than a big block
            # of the same red.
            core = cv2.erode(blob, self._core_kernel)
            if not core.any():
                core = blob
            redness = cv2.mean(colours.redness[window], core)[0]
            if nest and area >= NEST_AREA * config.min_area_px:
                inside = colours.part(window)
                nested, _ = self._components(image_bgr, red[window] & blob * 255, inside,
                                             _Surroundings(inside, blob,
                                                           config.contrast_min),
                                             (x0 + bx, y0 + by), roi, nest=False)
                if nested:  # this blob is their surroundings, not a marker itself
                    blobs += nested
                    continue
            if area > config.max_area_px:
                reason = "red area larger than max_area_px"
                continue
            circularity = _circularity(blob.view(np.bool_), area)
            if circularity < config.min_circularity:
                reason = f"best red blob not round enough (circularity {circularity:.2f})"
                continue
            # The blob test of `_stands_out`, on the core's means; the tint only if needed.
            if not (redness - surroundings.level >= config.contrast_min
                    or (redness >= surroundings.level
                        and abs(cv2.mean(colours.tint[window], core)[0] - surroundings.tint)
                        >= config.contrast_min)):
                reason = "red pixels, but none standing out from their surroundings"
                continue
            # The mask's own centroid (its first moments) is off by a fixed fraction of a
            # pixel where colour comes at half resolution; `vision.subpixel` says why and reads
            # the outline's pixels through the luma instead.
            refined = (edge_refined_centroid(image_bgr, blob.view(np.bool_), (x0 + bx, y0 + by))
                       if config.refine_edges else None)
            cu, cv = (refined if refined is not None
                      else (float(centroids[label][0]) + x0, float(centroids[label][1]) + y0))
            blobs.append(Detection(True, cu, cv, 0.0, area, circularity,
                                   (bx + x0, by + y0, bw, bh), roi, redness=redness))
        return blobs, reason

    def _choose(self, blobs: list[Detection], roi: Roi) -> Detection:
        """The winner among the blobs at least `rival_redness_ratio` as red as the reddest: the
        biggest and roundest; its confidence counts the others in that group as rivals."""
        floor = self.config.rival_redness_ratio * max(b.redness for b in blobs)
        rivals = sorted((b for b in blobs if b.redness >= floor), key=_score, reverse=True)
        runner_up = _score(rivals[1]) if len(rivals) > 1 else 0.0
        return self._finish(rivals[0], roi, runner_up)

    def _finish(self, best: Detection, roi: Roi, runner_up: float) -> Detection:
        """Attach the confidence: roundness x size x uniqueness, each in [0, 1]. A blob that is
        round, at least 4x min_area_px, and clearly better than any other red blob scores 1;
        an equally good rival halves it."""
        roundness = min(1.0, best.circularity / 0.8)
        size = min(1.0, best.area_px / (4.0 * self.config.min_area_px))
        uniqueness = 1.0 - 0.5 * min(1.0, runner_up / max(_score(best), 1e-9))
        return Detection(True, best.u_px, best.v_px, roundness * size * uniqueness,
                         best.area_px, best.circularity, best.bbox_px, roi,
                         redness=best.redness)


def _score(detection: Detection) -> float:
    return detection.area_px * detection.circularity**2


def _hue_weights(bands: tuple[tuple[int, int], ...]) -> NDArray[np.uint8]:
    """A 256-entry LUT over OpenCV hue: 255 at the centre of the bands' union, falling linearly
    to 0 at HUE_FALLOFF hues outside it (about a third at a band's edge)."""
    hues = np.arange(180)
    inside = np.zeros(180, bool)
    for low, high in bands:
        inside[low:high + 1] = True
    if inside.all():
        return np.full(256, 255, np.uint8)
    # Circular distance from every hue to the bands' edge (half-way to the nearest hue of the
    # other kind): positive depth inside the bands, negative outside.
    gap = np.abs(hues[:, None] - hues[None, :])
    gap = np.minimum(gap, 180 - gap)
    depth = np.where(inside, np.min(np.where(~inside[None, :], gap, 999), axis=1) - 0.5,
                     0.5 - np.min(np.where(inside[None, :], gap, 999), axis=1))
    weight = np.clip((depth + HUE_FALLOFF) / (depth.max() + HUE_FALLOFF), 0.0, 1.0)
    lut = np.zeros(256, np.uint8)
    lut[:180] = np.round(255 * weight).astype(np.uint8)
    return lut


def _tint_sines(hue_weight: NDArray[np.uint8]) -> NDArray[np.float32]:
    """A 256-entry LUT over OpenCV hue: the sine of the hue angle from the bands' centre
    (the hue of greatest weight); positive towards orange, negative towards magenta."""
    centre = int(np.argmax(hue_weight[:180]))
    angle = ((np.arange(256) - centre + 90) % 180 - 90) * (np.pi / 90.0)
    return np.sin(angle).astype(np.float32)


class _Colours:
    """A region's colour measures from its hue and saturation: the redness map at once, the
    tint map (which side of red, orange + or magenta -, -255 to 255) when first asked for."""

    def __init__(self, hue: NDArray[np.uint8], saturation: NDArray[np.uint8],
                 hue_weight: NDArray[np.uint8], tint_sine: NDArray[np.float32],
                 redness: NDArray[np.uint8] | None = None) -> None:
        self._hue, self._saturation, self._hue_weight = hue, saturation, hue_weight
        self._tint_sine = tint_sine
        self.redness = (cv2.multiply(cv2.LUT(hue, hue_weight), saturation, scale=1.0 / 255.0)
                        if redness is None else redness)
        self._tint: NDArray[np.float32] | None = None

    @property
    def tint(self) -> NDArray[np.float32]:
        if self._tint is None:
            self._tint = cv2.multiply(cv2.LUT(self._hue, self._tint_sine), self._saturation,
                                      dtype=cv2.CV_32F)
        return self._tint

    def part(self, window: tuple[slice, slice]) -> _Colours:
        part = _Colours(self._hue[window], self._saturation[window], self._hue_weight,
                        self._tint_sine, self.redness[window])
        if self._tint is not None:
            part._tint = self._tint[window]
        return part


class _Surroundings:
    """What a blob must stand out from, measured where `where` (a 0/nonzero mask) is set.

    `level` is the upper quartile of the redness: robust, not the mean (a reddish region under
    a quarter of those pixels or more sets it) and above most of a marker's own shading and
    JPEG blotches. `tint` is the mean tint of the pixels within `contrast` of that level (so
    of that reddish region, not of the grey beside it), worked out only when asked for.
    """

    def __init__(self, colours: _Colours, where: NDArray[np.uint8], contrast: int) -> None:
        counts = cv2.calcHist([colours.redness], [0], where, [256], [0, 256]).ravel().cumsum()
        self.level = int(np.searchsorted(counts, 0.75 * counts[-1]))
        self._colours, self._where, self._contrast = colours, where, contrast
        self._tint: float | None = None

    @property
    def tint(self) -> float:
        if self._tint is None:
            near_level = cv2.compare(self._colours.redness, self.level - self._contrast,
                                     cv2.CMP_GE)
            self._tint = cv2.mean(self._colours.tint,
                                  cv2.bitwise_and(self._where, near_level))[0]
        return self._tint


def _frame(height: int, width: int, ring_px: int) -> NDArray[np.uint8]:
    """A mask of a region's outer frame, `ring_px` wide."""
    ring_px = max(1, min(ring_px, height // 2, width // 2))
    frame = np.zeros((height, width), np.uint8)
    frame[:ring_px] = frame[height - ring_px:] = 255
    frame[:, :ring_px] = frame[:, width - ring_px:] = 255
    return frame


def _stands_out(red: NDArray[np.uint8], redness: NDArray[np.uint8], tint: NDArray[np.float32],
                level: NDArray[np.uint8] | int, tint_level: NDArray[np.float32] | float,
                contrast: int) -> NDArray[np.uint8]:
    """Red pixels `contrast` redder than their surroundings (`level`, `tint_level`: maps or
    numbers), or at least as red and leaning `contrast` less or the other way to orange or
    magenta than them: a marker on a salmon surface, or a crimson one on an orange-red
    surface, but not a salmon speck on a red one."""
    if isinstance(level, np.ndarray):
        redder = cv2.compare(redness, cv2.add(level, contrast), cv2.CMP_GE)
    elif level + contrast <= 255:
        redder = cv2.compare(redness, level + contrast, cv2.CMP_GE)
    else:
        redder = np.zeros_like(red)
    other_red = cv2.bitwise_and(
        cv2.compare(redness, level, cv2.CMP_GE),
        cv2.compare(cv2.absdiff(tint, tint_level), float(contrast), cv2.CMP_GE))
    return cv2.bitwise_and(red, cv2.bitwise_or(redder, other_red))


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
