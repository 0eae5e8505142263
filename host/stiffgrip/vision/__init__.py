"""stiffgrip's eyes: camera sources, red blob detection and tracking, camera models,
intrinsic/stereo/extrinsic calibration, triangulation, the front camera's jaw model (eq. 2) and
synthetic cameras that render the same scenes for simulation and tests.

    tracker = RedBlobTracker()
    with LiveCamera(0) as camera:              # or FileSource("run/front"), SyntheticSource(...)
        for frame in camera:
            hit = tracker.update(frame.image)
            if hit.found:
                p = along_axis_px(hit.uv_px, axis)   # then eq. 2: gripper_model.MarkerLine
"""

from .annotate import annotate
from .calibration import (
    BoardSpec,
    IntrinsicCalibration,
    RejectedView,
    StereoCalibration,
    ViewError,
    calibrate_intrinsics,
    calibrate_stereo,
    epipolar_distances_px,
    find_board_corners,
    read_image_folder,
)
from .camera_model import CameraIntrinsics
from .detection import Detection, DetectorConfig, RedBlobDetector, RedBlobTracker
from .errors import (
    CalibrationError,
    CameraUnavailable,
    DegenerateGeometry,
    EndOfStream,
    VisionError,
)
from .extrinsics import RigidFit, fit_rigid_transform, load_extrinsics, save_extrinsics
from .front_camera import (
    FrontCameraFit,
    along_axis_px,
    fit_front_camera,
    jaw_axis,
)
from .geometry import RigidTransform, look_at
from .pairing import FramePair, StereoPairer, pair_by_timestamp
from .sources import FileSource, Frame, FrameSource, LiveCamera, RawFrame, SyntheticSource
from .triangulation import StereoTriangulator, TriangulatedPoint

__all__ = [
    "BoardSpec", "CalibrationError", "CameraIntrinsics", "CameraUnavailable",
    "DegenerateGeometry", "Detection", "DetectorConfig", "EndOfStream", "FileSource", "Frame",
    "FramePair", "FrameSource", "FrontCameraFit", "IntrinsicCalibration",
    "LiveCamera", "RawFrame", "RedBlobDetector", "RedBlobTracker", "RejectedView", "RigidFit",
    "RigidTransform", "StereoCalibration", "StereoPairer", "StereoTriangulator",
    "SyntheticSource", "TriangulatedPoint", "ViewError", "VisionError", "along_axis_px",
    "annotate", "calibrate_intrinsics", "calibrate_stereo", "epipolar_distances_px",
    "find_board_corners", "fit_front_camera", "fit_rigid_transform", "jaw_axis",
    "load_extrinsics", "look_at", "pair_by_timestamp", "read_image_folder", "save_extrinsics",
]
