"""Fault injection on a byte transport, with ground truth.

`FaultInjectingTransport` wraps any Transport and, on the device-to-host direction only,
independently drops or corrupts (one random bit flipped) each byte with the given
probabilities. It records which bytes of the device's stream it hit (offsets count the bytes
the inner transport delivered, so they index the clean stream), so a test can work out exactly
which frames were damaged. `vanish()` makes the port disappear like a USB unplug: reads and
writes raise TransportClosed; `FlakyPort` is the matching factory that refuses to reopen until
`come_back()`.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field

from ..link.errors import PortUnavailable
from ..link.transport import Transport, TransportClosed


@dataclass
class FaultLog:
    """Ground truth of what the injector did, as offsets into the clean device stream."""

    dropped: list[int] = field(default_factory=list)
    corrupted: list[int] = field(default_factory=list)  # the bit flipped is in `flipped_bits`
    flipped_bits: list[int] = field(default_factory=list)
    clean: bytearray = field(default_factory=bytearray)  # the stream before faults (if kept)

    @property
    def damaged(self) -> set[int]:
        return set(self.dropped) | set(self.corrupted)


class _BernoulliGaps:
    """Offsets of successes of independent Bernoulli(p) trials, drawn as geometric gaps, so
    a stream of a million bytes costs a few thousand random draws, not a million."""

    def __init__(self, probability: float, rng: random.Random) -> None:
        if not 0.0 <= probability < 1.0:
            raise ValueError(f"a fault probability must be in [0, 1), got {probability}")
        self._log_q = math.log1p(-probability) if probability > 0 else 0.0
        self._rng = rng
        self.next = self._gap(-1)

    def _gap(self, after: int) -> int | float:
        if self._log_q == 0.0:
            return math.inf
        # P(gap = k) = (1-p)^k p for k = 0, 1, ...
        return after + 1 + int(math.log(1.0 - self._rng.random()) / self._log_q)

    def advance(self) -> None:
        self.next = self._gap(int(self.next))


class FaultInjectingTransport(Transport):
    """Drop or corrupt device-to-host bytes of `inner` with seeded, independent probabilities.

    corrupt_rate, drop_rate: per-byte probabilities (a byte both would hit is dropped).
    keep_clean: also keep the clean stream in `log.clean`, for ground truth.
    """

    def __init__(
        self,
        inner: Transport,
        corrupt_rate: float = 0.0,
        drop_rate: float = 0.0,
        seed: int = 0,
        *,
        keep_clean: bool = False,
        log: FaultLog | None = None,
    ) -> None:
        super().__init__(f"faulty({inner.name})")
        self.inner = inner
        self.log = log if log is not None else FaultLog()
        self._keep_clean = keep_clean
        self._rng = random.Random(seed)
        self._drops = _BernoulliGaps(drop_rate, self._rng)
        self._corruptions = _BernoulliGaps(corrupt_rate, self._rng)
        self._offset = 0  # bytes delivered by the inner transport so far
        self._vanished = False

    @property
    def vanished(self) -> bool:
        return self._vanished

    def vanish(self) -> None:
        """The port is gone: every read and write from now on raises TransportClosed."""
        self._vanished = True

    def _read(self, max_bytes: int, timeout_s: float) -> bytes:
        if self._vanished:
            raise TransportClosed(f"{self.name}: the device vanished")
        data = self.inner.read(max_bytes, timeout_s)
        if not data:
            return data
        start, end = self._offset, self._offset + len(data)
        self._offset = end
        if self._keep_clean:
            self.log.clean += data
        if self._drops.next >= end and self._corruptions.next >= end:
            return data
        damaged = bytearray(data)
        drop_at: list[int] = []
        while self._corruptions.next < end:
            offset = int(self._corruptions.next)
            bit = self._rng.randrange(8)
            damaged[offset - start] ^= 1 << bit
            self.log.corrupted.append(offset)
            self.log.flipped_bits.append(bit)
            self._corruptions.advance()
        while self._drops.next < end:
            offset = int(self._drops.next)
            drop_at.append(offset - start)
            self.log.dropped.append(offset)
            self._drops.advance()
        for index in reversed(drop_at):
            del damaged[index]
        return bytes(damaged)

    def _write(self, data: bytes) -> None:
        if self._vanished:
            raise TransportClosed(f"{self.name}: the device vanished")
        self.inner.write(data)

    def _close(self) -> None:
        self.inner.close()


class FlakyPort:
    """A transport factory for a port that can vanish and come back (a USB unplug).

    open_inner: returns a fresh inner Transport (for an in-process emulator, one whose reads
        start at the device's present; bytes sent while unplugged are lost).
    on_come_back: called when the port comes back, e.g. to advance an in-process emulator
        over the outage and discard what it sent into the void.
    """

    def __init__(
        self,
        open_inner: Callable[[], Transport],
        corrupt_rate: float = 0.0,
        drop_rate: float = 0.0,
        seed: int = 0,
        on_come_back: Callable[[], object] | None = None,
    ) -> None:
        self._open_inner = open_inner
        self._corrupt_rate = corrupt_rate
        self._drop_rate = drop_rate
        self._seed = seed
        self._on_come_back = on_come_back
        self._present = True
        self.current: FaultInjectingTransport | None = None
        self.opens = 0
        self.refused_opens = 0

    def __call__(self) -> FaultInjectingTransport:
        if not self._present:
            self.refused_opens += 1
            raise PortUnavailable("no such device (unplugged)")
        self.opens += 1
        self.current = FaultInjectingTransport(
            self._open_inner(),
            self._corrupt_rate,
            self._drop_rate,
            seed=self._seed + self.opens,
        )
        return self.current

    def unplug(self) -> None:
        self._present = False
        if self.current is not None:
            self.current.vanish()

    def come_back(self) -> None:
        if self._on_come_back is not None:
            self._on_come_back()
        self._present = True
