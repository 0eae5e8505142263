"""`LinkForceSensor`: the session's `ForceSensor` over a `ForceLink`, for every rig.

The link may run its reader in the owner's thread (`poll()`, the fast rig on a simulated clock)
or in its own thread (`start()`, the real-time and hardware rigs); `read()` only drains the
link's queue, so it works the same either way.
"""

from __future__ import annotations

from typing import Any

from ...link import ForceLink, LinkError
from ...link.records import ForceSample
from ...protocol import version_text
from ..interfaces import DeviceHealth


class LinkForceSensor:
    """A session `ForceSensor` over a `ForceLink` (samples in N, times on the link's clock)."""

    def __init__(self, link: ForceLink) -> None:
        self.link = link

    def sync(self) -> bool:
        """Everything the board sent up to now is read (see `ForceLink.sync`); False when the
        link is down or its reader was late."""
        try:
            return self.link.sync()
        except LinkError:  # the port is gone: nothing more will come from it
            return False

    def connected(self) -> bool:
        """The board's port is there (False once it vanished: unplugged)."""
        return self.link.connected

    def read(self) -> list[ForceSample]:
        # The one place a sample without a force (an uncalibrated board) is left out: the
        # link hands those on, for `calibrate force`, which needs their raw counts.
        return [sample for sample in self.link.read_samples() if sample.force_n is not None]

    def health(self) -> DeviceHealth:
        board = self.link.board
        if board is None:
            return DeviceHealth("force board", False, "no HELLO: the board is not connected")
        if not board.calibration_valid:
            return DeviceHealth("force board", False, "uncalibrated: run `stiffgrip calibrate "
                                "force` first")
        if not board.streaming:
            return DeviceHealth("force board", False, "not streaming force samples")
        version = version_text(board.firmware_version)
        return DeviceHealth("force board", True, f"{board.board}, firmware {version}, "
                            f"{board.sample_rate_hz} Hz, calibrated")

    def stats(self) -> dict[str, Any]:
        return self.link.stats.as_dict()
