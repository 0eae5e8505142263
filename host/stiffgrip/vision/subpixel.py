"""A blob's centroid to a tenth of a pixel, read through the image's sharp brightness.

Webcams carry colour at half resolution (MJPEG's 4:2:2 or 4:2:0 chroma; a Bayer sensor's
demosaicing), so the edge of a red mask lands up to a pixel off, by an amount that depends on
where the edge falls on the two-pixel colour grid. A still blob's mask centroid is then off by
a fixed 0.2-0.5 px, which a stereo pair half a metre away turns into millimetres of depth
(and the two cameras' errors do not cancel). Brightness (luma) keeps the full resolution.

So, around the mask's outline, each pixel's share of the blob is read from its luma, between
that of the nearest pixel surely inside and the nearest surely outside (from its chroma where
those two are too alike in brightness); pixels surely inside count whole, those surely outside
not at all, and the centroid is the first moment of the shares. On the simulated stereo pair
(JPEG quality 90, 4:2:0) a 40 mm block's centroid error fell from 0.12-0.25 px rms to
0.02-0.08 px.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

BAND_PX = 1  # how far colour bleeds past an edge, each way: the band where shares are read
MIN_CONTRAST = 15  # grey levels between inside and outside for a share to be read from them
_PAD_PX = BAND_PX + 3  # room round the blob for pixels surely outside it


class _Nearest:
    """Where, for each of some pixels of a window, the nearest pixel of `source` is."""

    def __init__(self, source: NDArray[np.bool_]) -> None:
        # 3x3 distances: the nearest of the few pixels a band pixel has on either side
        _, self._labels = cv2.distanceTransformWithLabels(
            (~source).view(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
        rows, cols = np.nonzero(source)
        self._rows = np.zeros(int(self._labels.max()) + 1, np.intp)
        self._cols = np.zeros_like(self._rows)
        at = self._labels[rows, cols]
        self._rows[at], self._cols[at] = rows, cols

    def of(self, rows: NDArray[np.intp], cols: NDArray[np.intp]
           ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """The nearest source pixel (rows, cols) of each pixel (rows, cols)."""
        at = self._labels[rows, cols]
        return self._rows[at], self._cols[at]


def edge_refined_centroid(image_bgr: NDArray[np.uint8], blob: NDArray[np.bool_],
                          top_left_px: tuple[int, int]) -> tuple[float, float] | None:
    """The centroid (u, v in px) of the blob whose mask `blob` (bool, its bounding box's size)
    sits at `top_left_px` in image_bgr, with its outline's pixels counted by their share (the
    module docstring); None when the blob is too thin to have an inside or fills its
    surroundings, where the caller keeps the mask's own centroid."""
    height, width = image_bgr.shape[:2]
    bx, by = top_left_px
    bh, bw = blob.shape
    x0, y0 = max(0, bx - _PAD_PX), max(0, by - _PAD_PX)
    x1, y1 = min(width, bx + bw + _PAD_PX), min(height, by + bh + _PAD_PX)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    mask[by - y0:by - y0 + bh, bx - x0:bx - x0 + bw] = blob.view(np.uint8)
    kernel = np.ones((2 * BAND_PX + 1,) * 2, np.uint8)
    inside = cv2.erode(mask, kernel)
    outside = cv2.dilate(mask, kernel) == 0
    if not inside.any() or not outside.any():
        return None
    rows, cols = np.nonzero(~(inside.view(np.bool_) | outside))  # the band round the outline
    share = mask[rows, cols].astype(np.float32)  # where no share can be read: the mask's
    if len(rows):
        window = cv2.cvtColor(image_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2YCrCb)
        inner = _Nearest(inside.view(np.bool_)).of(rows, cols)
        outer = _Nearest(outside).of(rows, cols)
        unread = np.ones(len(rows), np.bool_)
        for channel in (0, 1):  # luma first: chroma is the blurred one
            values = window[:, :, channel].astype(np.float32)
            here, inner_value, outer_value = (values[rows, cols], values[inner],
                                              values[outer])
            difference = inner_value - outer_value
            readable = unread & (np.abs(difference) >= MIN_CONTRAST)
            share[readable] = np.clip((here[readable] - outer_value[readable])
                                      / difference[readable], 0.0, 1.0)
            unread &= ~readable
            if not unread.any():
                break
    moments = cv2.moments(inside, binaryImage=True)
    total = moments["m00"] + float(share.sum())
    if total <= 0.0:
        return None
    u = (moments["m10"] + float(share @ cols)) / total
    v = (moments["m01"] + float(share @ rows)) / total
    return x0 + u, y0 + v
