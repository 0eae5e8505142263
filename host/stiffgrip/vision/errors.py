"""The vision layer's exceptions: one small hierarchy, so a caller can catch "the camera is gone"
(`CameraUnavailable`), "this calibration is not good enough" (`CalibrationError`), "these
points cannot define a pose" (`DegenerateGeometry`) or any vision failure (`VisionError`)
without parsing messages.
"""

from __future__ import annotations


class VisionError(Exception):
    """Any failure in the vision layer."""


class CameraUnavailable(VisionError):
    """A camera, video file or image folder could not be opened or stopped delivering frames."""


class EndOfStream(VisionError):
    """A finite source (a video file, a folder, a synthetic run) has no more frames."""


class CalibrationError(VisionError):
    """A calibration was refused: too few good views, too short a sweep, a bad file."""


class DegenerateGeometry(VisionError):
    """Points, rays or a sweep that cannot determine the requested quantity."""
