"""MCU time to host time.

The board stamps each sample with a u32 microsecond count that wraps every 2^32 us (71.6 min)
and restarts at every reset. `U32Unwrapper` turns it into a monotonically increasing integer;
`ClockMapper` maps that to host seconds with an offset plus a drift, fitted to the lower
envelope of (host arrival time - MCU time): USB and scheduling delays only ever add to the
arrival time, so the smallest differences are the ones closest to the true clock relation.
"""

from __future__ import annotations

from collections import deque

U32_RANGE = 1 << 32
HALF_U32_RANGE = 1 << 31
US_PER_S = 1_000_000


class U32Unwrapper:
    """u32 microseconds -> monotonically increasing int microseconds.

    Consecutive values are taken to be less than half the wrap period (35.8 min) apart, which
    holds while a board is streaming. A step backwards means the board reset (its clock
    restarted): it is counted in `resets` and a new epoch starts just after the last value, so
    the result stays monotonic; the caller should then also reset its `ClockMapper`.
    """

    def __init__(self) -> None:
        # The state is public so that a hot loop can inline the common forward step:
        # last_us += (raw - last_raw) & 0xFFFFFFFF, when that is below 2**31.
        self.last_raw: int | None = None  # None: the next value starts an epoch
        self.last_us = 0
        self._epoch_us = 0  # added to the raw clock of the current boot
        self.resets = 0

    def unwrap(self, raw_us: int) -> int:
        """The unwrapped time of `raw_us` (a u32), in microseconds."""
        last_raw = self.last_raw
        if last_raw is None:
            self.last_raw = raw_us
            self.last_us = self._epoch_us + raw_us
            return self.last_us
        step = (raw_us - last_raw) & (U32_RANGE - 1)
        if step >= HALF_U32_RANGE:  # backwards: the clock restarted
            self.resets += 1
            self.new_epoch(raw_us)
            return self.last_us
        self.last_raw = raw_us
        self.last_us += step
        return self.last_us

    def new_epoch(self, raw_us: int | None = None) -> None:
        """Start a new boot: the next value (or `raw_us`) continues just above the last one."""
        if self.last_raw is not None or self.last_us != self._epoch_us:
            self._epoch_us = self.last_us + 1  # else nothing was unwrapped since the last epoch
        self.last_raw = None
        if raw_us is not None:
            self.last_raw = raw_us
            self._epoch_us -= raw_us
            self.last_us = self._epoch_us + raw_us


class ClockMapper:
    """Map unwrapped MCU microseconds to host seconds: host = host_ref + (mcu - mcu_ref) * rate.

    Observations are grouped in buckets of `bucket_s` of MCU time; each bucket keeps only its
    lowest (host - mcu) point. A least-squares line through the last `window_buckets` minima
    gives the offset and the drift. Until two buckets are complete, the mapping is the lowest
    offset seen, with no drift. The mapped time includes the link's minimum latency (which no
    host-side method can separate from the clock offset).
    """

    def __init__(self, bucket_s: float = 0.5, window_buckets: int = 120) -> None:
        if bucket_s <= 0 or window_buckets < 2:
            raise ValueError("bucket_s must be > 0 and window_buckets >= 2")
        self._bucket_us = int(bucket_s * US_PER_S)
        self._minima: deque[tuple[int, float]] = deque(maxlen=window_buckets)
        self.reset()

    def reset(self) -> None:
        """Forget everything (the MCU clock restarted)."""
        self._minima.clear()
        self._bucket_end_us: int | None = None
        self._bucket_min: tuple[int, float] | None = None
        self._ref_mcu_us = 0
        self._ref_host_s = 0.0
        self._drift = 0.0  # (host seconds per MCU second) - 1
        self._fitted = False
        self._seen = False

    @property
    def ready(self) -> bool:
        """True once at least one observation has been made."""
        return self._seen

    @property
    def drift_ppm(self) -> float:
        """Host clock rate relative to the MCU clock, minus one, in parts per million."""
        return self._drift * 1e6

    def observe(self, mcu_us: int, host_s: float) -> None:
        """A frame stamped `mcu_us` (unwrapped MCU microseconds) arrived at `host_s` seconds.

        Only the latest sample of each received chunk needs to be observed: earlier samples of
        the same chunk arrived at the same time, so their (host - mcu) is never lower.
        """
        difference_s = host_s - mcu_us * 1e-6
        if self._bucket_end_us is None:
            self._bucket_end_us = mcu_us + self._bucket_us
        elif mcu_us >= self._bucket_end_us:
            if self._bucket_min is not None:
                self._minima.append(self._bucket_min)
                self._bucket_min = None
                if len(self._minima) >= 2:
                    self._fit()
            self._bucket_end_us = mcu_us + self._bucket_us
        current = self._bucket_min
        if current is None or difference_s < current[1]:
            self._bucket_min = (mcu_us, difference_s)
        if not self._fitted and (not self._seen or difference_s < self._ref_host_s):
            # Offset only (no drift yet): host = mcu + the lowest difference seen.
            self._ref_host_s = difference_s
        self._seen = True

    def coefficients(self) -> tuple[int, float, float]:
        """(ref_mcu_us, ref_host_s, host seconds per MCU microsecond), for inlining
        host_s = ref_host_s + (mcu_us - ref_mcu_us) * scale. They change only in observe()."""
        return self._ref_mcu_us, self._ref_host_s, 1e-6 * (1.0 + self._drift)

    def to_host_s(self, mcu_us: int) -> float:
        """Host time, in seconds, of the MCU instant `mcu_us` (unwrapped microseconds)."""
        return self._ref_host_s + (mcu_us - self._ref_mcu_us) * 1e-6 * (1.0 + self._drift)

    def _fit(self) -> None:
        """Least squares of difference = mean_y + slope * (mcu - mean_x) over the minima."""
        minima = self._minima
        count = len(minima)
        mean_x = sum(m for m, _ in minima) / count
        mean_y = sum(d for _, d in minima) / count
        sxx = sum((m - mean_x) ** 2 for m, _ in minima)
        sxy = sum((m - mean_x) * (d - mean_y) for m, d in minima)
        slope_per_us = sxy / sxx if sxx > 0 else 0.0
        # host = mcu * 1e-6 + difference, so d(host)/d(mcu) = 1e-6 * (1 + slope * 1e6).
        self._drift = slope_per_us * 1e6
        self._ref_mcu_us = int(mean_x)
        self._ref_host_s = (
            self._ref_mcu_us * 1e-6 + mean_y + (self._ref_mcu_us - mean_x) * slope_per_us
        )
        self._fitted = True
