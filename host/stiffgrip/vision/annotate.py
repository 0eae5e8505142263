"""Draw a detection onto a copy of the image, for people checking the detector's work."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .detection import Detection

FOUND_BGR = (0, 255, 0)
MISSING_BGR = (0, 165, 255)
ROI_BGR = (255, 160, 0)


def annotate(image_bgr: NDArray[np.uint8], detection: Detection) -> NDArray[np.uint8]:
    """A copy with the search region, the blob's box, a cross at the centroid and the numbers."""
    out = image_bgr.copy()
    if detection.searched_px is not None:
        x, y, w, h = detection.searched_px
        if (w, h) != (out.shape[1], out.shape[0]):
            cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), ROI_BGR, 1)
    if not detection.found:
        cv2.putText(out, f"not found: {detection.reason}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5, MISSING_BGR, 1, cv2.LINE_AA)
        return out
    x, y, w, h = detection.bbox_px  # type: ignore[misc]
    cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), FOUND_BGR, 1)
    # Sub-pixel cross: drawMarker takes integer pixels, so use fixed-point lines instead.
    shift = 4
    centre = np.array([detection.u_px, detection.v_px]) * (1 << shift)
    for delta in ((8, 0), (0, 8)):
        d = np.array(delta) * (1 << shift)
        start, end = (centre - d).round().astype(int), (centre + d).round().astype(int)
        cv2.line(out, tuple(int(v) for v in start), tuple(int(v) for v in end), FOUND_BGR, 1,
                 cv2.LINE_AA, shift)
    label = (f"u={detection.u_px:.2f} v={detection.v_px:.2f} "
             f"conf={detection.confidence:.2f} area={detection.area_px}")
    cv2.putText(out, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, FOUND_BGR, 1, cv2.LINE_AA)
    return out
