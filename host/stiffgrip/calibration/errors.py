"""What can go wrong while calibrating the force sensor: one small hierarchy, so a caller can
catch "the run was refused" without parsing messages. Every message says what happened and
what to do; none of them leaves a new calibration on the board."""

from __future__ import annotations


class CalibrationError(Exception):
    """A calibration run (or a check) stopped; the board keeps the calibration it had."""


class PointsFileError(CalibrationError):
    """The known-loads file is missing, unparseable or unusable."""


class ConditioningFailed(CalibrationError):
    """The conditioning cycles did not show the sensor loading and unloading as asked."""


class AdcSaturated(CalibrationError):
    """The ADC read its top value: the load is beyond what the divider can measure."""


class NonMonotonicResponse(CalibrationError):
    """A heavier load did not read higher than a lighter one."""


class LoadDisturbed(CalibrationError):
    """The reading moved while it was being averaged (a weight was removed or bumped)."""


class NotSettled(CalibrationError):
    """The reading never settled within the time allowed."""


class FitRejected(CalibrationError):
    """No calibration model fits the points well enough to be written."""


class StoreFailed(CalibrationError):
    """Writing or verifying the record on the board failed."""


class BoardLost(CalibrationError):
    """The link to the board went away mid-procedure."""


class NoOperator(CalibrationError):
    """A guided run's prompt found its input closed (EOF): nobody is there to place loads."""
