"""`EventScheduler`: run callbacks at given times on the rig's clock, in one thread.

What the simulated rig's faults and damage are scheduled with: each event runs once, at its
time or as soon after as the machine allows; every event that ran is logged with the time it
was due and the time it ran, for the truth the session is scored against.
"""

from __future__ import annotations

import heapq
import itertools
import threading
from collections.abc import Callable
from dataclasses import dataclass

from ..clock import RigClock


@dataclass(frozen=True)
class RanEvent:
    """One event that ran: its name, when it was due and when it ran (s, the rig's clock),
    and what its callback raised ("" if nothing)."""

    name: str
    due_s: float
    ran_s: float
    error: str = ""


class EventScheduler:
    """Callbacks at times on `clock`; call `close()` when done."""

    def __init__(self, clock: RigClock) -> None:
        self.clock = clock
        self.ran: list[RanEvent] = []
        self._heap: list[tuple[float, int, str, Callable[[], object]]] = []
        self._order = itertools.count()
        self._condition = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="rig-schedule", daemon=True)
        self._thread.start()

    def at(self, t_s: float, name: str, callback: Callable[[], object]) -> None:
        """Run callback at t_s (s, the rig's clock); a time already past runs at once."""
        with self._condition:
            heapq.heappush(self._heap, (t_s, next(self._order), name, callback))
            self._condition.notify()

    def pending(self) -> list[tuple[float, str]]:
        with self._condition:
            return sorted((t_s, name) for t_s, _, name, _ in self._heap)

    def _run(self) -> None:
        while True:
            with self._condition:
                while not self._stopping:
                    wait_s = (self._heap[0][0] - self.clock.now() if self._heap else None)
                    if wait_s is not None and wait_s <= 0:
                        break
                    self._condition.wait(wait_s)
                if self._stopping:
                    return
                due_s, _, name, callback = heapq.heappop(self._heap)
            error = ""
            try:
                callback()
            except Exception as failure:  # one event failing must not stop the others
                error = f"{type(failure).__name__}: {failure}"
            self.ran.append(RanEvent(name, due_s, self.clock.now(), error))

    def close(self) -> None:
        with self._condition:
            self._stopping = True
            self._condition.notify()
        self._thread.join(timeout=2.0)
