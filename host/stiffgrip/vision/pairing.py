"""Pairing frames from two cameras that are not hardware-synchronised (two C170s).

Each left frame is matched to the right frame nearest in time, if that is within `slop_s` and
the match is mutual (no other frame on either side is closer); everything else is counted as
unpaired. Works on live streams (push frames as they arrive, take pairs when they are certain)
and on recordings (push everything, then `flush()`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from .sources import Frame


@dataclass(frozen=True)
class FramePair:
    left: Frame
    right: Frame

    @property
    def skew_s(self) -> float:
        """Right timestamp minus left timestamp."""
        return self.right.timestamp_s - self.left.timestamp_s

    @property
    def timestamp_s(self) -> float:
        return (self.left.timestamp_s + self.right.timestamp_s) / 2


class StereoPairer:
    """Nearest-timestamp pairing within a slop. A frame is paired only once the next frame on
    its own side has arrived (or at `flush()`), since that frame might be the closer match: so
    pairs come out one frame late, and never wrong."""

    def __init__(self, slop_s: float = 0.010) -> None:
        if slop_s < 0:
            raise ValueError("slop_s must be 0 or more")
        self.slop_s = slop_s
        self._left: deque[Frame] = deque()
        self._right: deque[Frame] = deque()
        self.unpaired_left = 0
        self.unpaired_right = 0
        self.pairs_made = 0

    def push_left(self, frame: Frame) -> list[FramePair]:
        self._left.append(frame)
        return self._match(final=False)

    def push_right(self, frame: Frame) -> list[FramePair]:
        self._right.append(frame)
        return self._match(final=False)

    def flush(self) -> list[FramePair]:
        """Pair what can be paired now that no more frames will come; count the rest."""
        pairs = self._match(final=True)
        self.unpaired_left += len(self._left)
        self.unpaired_right += len(self._right)
        self._left.clear()
        self._right.clear()
        return pairs

    def _match(self, final: bool) -> list[FramePair]:
        pairs = []
        while self._left and self._right:
            left_first = self._left[0].timestamp_s <= self._right[0].timestamp_s
            early, late = (self._left, self._right) if left_first else (self._right, self._left)
            gap = late[0].timestamp_s - early[0].timestamp_s
            if gap > self.slop_s:
                self._discard(early, left_first)  # nothing later can come closer to it
                continue
            if len(early) < 2:
                if not final:
                    break  # the next frame on the early side might be closer: wait for it
            elif abs(early[1].timestamp_s - late[0].timestamp_s) < gap:
                self._discard(early, left_first)
                continue
            first, second = early.popleft(), late.popleft()
            pairs.append(FramePair(first, second) if left_first else FramePair(second, first))
        self.pairs_made += len(pairs)
        return pairs

    def _discard(self, queue: deque[Frame], is_left: bool) -> None:
        queue.popleft()
        if is_left:
            self.unpaired_left += 1
        else:
            self.unpaired_right += 1


def pair_by_timestamp(left: list[Frame], right: list[Frame],
                      slop_s: float = 0.010) -> tuple[list[FramePair], int, int]:
    """Pair two recorded streams (each in time order): (pairs, unpaired left, unpaired right)."""
    pairer = StereoPairer(slop_s)
    events = sorted([(f.timestamp_s, 0, f) for f in left] + [(f.timestamp_s, 1, f) for f in right],
                    key=lambda e: (e[0], e[1]))
    pairs: list[FramePair] = []
    for _, side, frame in events:
        pairs += pairer.push_left(frame) if side == 0 else pairer.push_right(frame)
    pairs += pairer.flush()
    return pairs, pairer.unpaired_left, pairer.unpaired_right
