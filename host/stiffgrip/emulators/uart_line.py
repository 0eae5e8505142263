"""One direction of a UART, on the MCU's cycle clock: bytes cross it at baud/10 bytes per second.

A byte is 10 bit times on the wire (start, 8 data, stop). The line is idle until bytes are put
on it; the first starts crossing at once and each next one when the one before has crossed, so
a byte put at cycle c on an idle line has crossed at c + 10 * cycles_per_s / baud. Instants are
kept in "baud-cycles" (cycles times baud), in which one byte takes exactly 10 * cycles_per_s:
no instant rounds off, however long the run. A cycle asked for is the first whole cycle at or
after the instant.

The line holds each byte until it is taken, which is at or after it has crossed. `capacity`
bounds the bytes held, as the firmware's transmit ring bounds what waits for the UART there;
None means no bound (the host's side of the receive wire).
"""

from __future__ import annotations

import math

BITS_PER_BYTE = 10  # start, 8 data, stop
NEVER = math.inf


class UartLine:
    """Bytes in flight on one UART direction; every time is an integer MCU cycle.

    baud:          bits per second on the wire.
    cycles_per_s:  the MCU clock, cycles per second.
    capacity:      the most bytes the line holds (put refuses nothing: ask `fits` first), or
                   None for no bound.
    """

    __slots__ = ("_byte_time", "_head_crossed", "_held", "baud", "capacity")

    def __init__(self, baud: int, cycles_per_s: int, capacity: int | None = None) -> None:
        if baud <= 0 or cycles_per_s <= 0:
            raise ValueError(f"baud and cycles_per_s must be positive, got {baud}, {cycles_per_s}")
        self.baud = baud
        self.capacity = capacity
        self._byte_time = BITS_PER_BYTE * cycles_per_s  # one byte, in baud-cycles
        self._held = bytearray()
        self._head_crossed = 0  # baud-cycle at which the first held byte has crossed

    def __len__(self) -> int:
        """Bytes held: put and not yet taken."""
        return len(self._held)

    def clear(self) -> None:
        self._held.clear()

    def fits(self, count: int) -> bool:
        """Whether `count` more bytes fit within the capacity now."""
        return self.capacity is None or len(self._held) + count <= self.capacity

    def put(self, data: bytes, cycle: int) -> None:
        """Queue `data` at `cycle`; on an idle line its first byte starts crossing then."""
        if not self._held:
            self._head_crossed = cycle * self.baud + self._byte_time
        self._held += data

    def find(self, value: int) -> int:
        """Index of the first held byte equal to `value` (0 is the oldest), or -1."""
        return self._held.find(value)

    def crossed_cycle_of(self, value: int) -> float:
        """The cycle by which the first held byte equal to `value` has crossed (inf if none)."""
        index = self._held.find(value)
        return NEVER if index < 0 else self.crossed_cycle(index)

    def crossed_cycle(self, index: int) -> int:
        """The cycle by which the held byte at `index` (0 is the oldest) has crossed."""
        crossed = self._head_crossed + index * self._byte_time
        return -(-crossed // self.baud)

    def room_cycle(self, count: int) -> int:
        """The cycle by which enough bytes have crossed for `count` more to fit (call it only
        when they do not fit now, and only if they are taken as they cross)."""
        must_leave = len(self._held) + count - self.capacity  # type: ignore[operator]
        return self.crossed_cycle(must_leave - 1)

    def take(self, count: int) -> bytes:
        """Remove and return the `count` oldest bytes (the caller knows they have crossed)."""
        data = bytes(self._held[:count])
        del self._held[:count]
        self._head_crossed += count * self._byte_time
        return data

    def take_crossed(self, cycle: int) -> bytes:
        """Remove and return every held byte that has crossed by `cycle`."""
        now = cycle * self.baud
        held = self._held
        if not held or now < self._head_crossed:
            return b""
        # take(), inlined: this runs several times per sample.
        count = min(len(held), (now - self._head_crossed) // self._byte_time + 1)
        data = bytes(held[:count])
        del held[:count]
        self._head_crossed += count * self._byte_time
        return data
