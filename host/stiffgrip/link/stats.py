"""What the force link has seen: every good frame, every reject by reason, every loss."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from ..protocol import REJECT_REASONS


def _zero_rejects() -> dict[str, int]:
    return dict.fromkeys(REJECT_REASONS, 0)


@dataclass
class LinkStats:
    """Counters of one ForceLink since it was created (they survive reconnects).

    `lost_frames` counts gaps in the device's frame `seq` (any frame type, whatever the cause:
    corruption, dropped bytes, a missed reconnect window). `lost_samples` counts samples the
    board took while streaming that never arrived, exactly, from gaps in `t_us`
    (`round(gap / period) - 1`); the board's own reasons for some of them are in `status`
    (`samples_dropped_tx`, `sample_overruns`).
    """

    frames_ok: int = 0
    rejects: dict[str, int] = field(default_factory=_zero_rejects)
    lost_frames: int = 0
    lost_samples: int = 0
    samples_received: int = 0
    queue_overflows: int = 0  # samples dropped because the host-side queue was full
    unmatched_replies: int = 0  # ACK/NACK for no pending command (late, or after a retry)
    reconnects: int = 0
    board_resets: int = 0
    status: dict[str, Any] | None = None  # the latest STATUS fields from the board
    sample_rate_hz: float | None = None  # received samples per host second, lately (0.5 s)
    nominal_rate_hz: float | None = None  # what the board says it samples at
    bytes_received: int = 0

    @property
    def frames_rejected(self) -> int:
        return sum(self.rejects.values())

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy."""
        data = asdict(self)
        data["frames_rejected"] = self.frames_rejected
        return data
