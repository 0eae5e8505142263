"""Why a gripper calibration was refused: one exception per cause, under one base class.

A caller (the CLI, a notebook) can catch `GripperCalibrationError` for "the calibration did
not produce a value", or one subclass to react to one cause; each message says what was seen
and what to do.
"""

from __future__ import annotations


class GripperCalibrationError(Exception):
    """The calibration could not produce a trustworthy k_g; the message says why."""


class NoContactError(GripperCalibrationError):
    """The jaw closed without the force reaching the contact threshold."""


class TooFewPointsError(GripperCalibrationError):
    """Too few squeeze points after contact, or too small a force span, to fit a line."""


class NonMonotonicForceError(GripperCalibrationError):
    """The force fell while the squeeze rose: slipping, a moving block or a drifting sensor."""


class SaturationError(GripperCalibrationError):
    """The servo reached its torque limit (or overloaded) or the force ADC its full scale."""


class ImplausibleStiffnessError(GripperCalibrationError):
    """The fitted k_g is outside the plausible range, or the line does not explain the data."""


class NotRigidError(GripperCalibrationError):
    """The camera saw the jaw (the block's face) move under load: the block is not rigid."""


class SensorError(GripperCalibrationError):
    """A sensor delivered nothing usable (no force samples, an uncalibrated board)."""
