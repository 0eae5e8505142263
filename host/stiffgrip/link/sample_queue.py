"""The bounded queue between the force link's reader and its owner.

Samples are kept as columns, one batch per received chunk, and become ForceSample objects only
when taken: the reader then does no per-sample object work beyond the decoder's. When the queue
is full the oldest samples are dropped, and counted, never silently.
"""

from __future__ import annotations

import threading
from collections import deque

from ..protocol import INT32_MIN
from .records import ForceSample


class SampleBatch:
    """Samples of one received chunk, as columns; ForceSamples are built only when taken, so
    the reader does no per-sample object work beyond the decoder's."""

    __slots__ = ("clock_map", "fields", "mcu_times", "start")

    def __init__(
        self,
        mcu_times: list[int],
        clock_map: tuple[int, float, float],
        fields: list[tuple[int, int, int]],
    ) -> None:
        self.mcu_times = mcu_times  # unwrapped
        self.clock_map = clock_map  # ClockMapper.coefficients() when the batch arrived
        self.fields = fields  # (t_us u32, raw_counts, force_mn) as decoded
        self.start = 0  # samples before this index have been taken or dropped

    def __len__(self) -> int:
        return len(self.mcu_times)

    def samples(self, start: int, end: int) -> list[ForceSample]:
        new_tuple = tuple.__new__  # builds each NamedTuple in C, without _make's Python frame
        ref_mcu_us, ref_host_s, scale = self.clock_map
        return [
            new_tuple(
                ForceSample,
                (
                    t_us,
                    ref_host_s + (t_us - ref_mcu_us) * scale,
                    counts,
                    None if force_mn == INT32_MIN else force_mn / 1000,
                ),
            )
            for t_us, (_, counts, force_mn) in zip(
                self.mcu_times[start:end], self.fields[start:end], strict=True
            )
        ]


class SampleQueue:
    """Thread-safe FIFO of samples with a bound; `put` returns how many old samples it dropped."""

    def __init__(self, max_samples: int) -> None:
        if max_samples < 1:
            raise ValueError(
                f"the sample queue needs room for at least 1 sample, not {max_samples}"
            )
        self.max_samples = max_samples
        self._batches: deque[SampleBatch] = deque()
        self._queued = 0
        self._lock = threading.Lock()  # held while samples are added or taken: exact counts

    def __len__(self) -> int:
        return self._queued

    def put(self, batch: SampleBatch) -> int:
        """Queue a batch; returns the number of oldest samples dropped to make room."""
        with self._lock:
            self._batches.append(batch)
            self._queued += len(batch)
            overflow = self._queued - self.max_samples
            if overflow > 0:
                self._drop_oldest(overflow)
        return max(0, overflow)

    def take(self, max_count: int | None = None) -> list[ForceSample]:
        """Up to max_count samples (all when None), oldest first."""
        taken: list[tuple[SampleBatch, int, int]] = []
        with self._lock:
            wanted = self._queued if max_count is None else min(max_count, self._queued)
            self._queued -= wanted
            batches = self._batches
            while wanted:
                batch = batches[0]
                end = min(len(batch), batch.start + wanted)
                taken.append((batch, batch.start, end))
                wanted -= end - batch.start
                if end == len(batch):
                    batches.popleft()
                else:
                    batch.start = end
        samples: list[ForceSample] = []
        for batch, start, end in taken:  # outside the lock: the reader need not wait for this
            samples += batch.samples(start, end)
        return samples

    def _drop_oldest(self, count: int) -> None:
        batches = self._batches
        while count > 0:
            oldest = batches[0]
            available = len(oldest) - oldest.start
            if available <= count:
                batches.popleft()
                count -= available
                self._queued -= available
            else:
                oldest.start += count
                self._queued -= count
                count = 0
