"""The grasp's force checks, apart from the state machine that acts on them.

Pure: each check is handed the numbers it judges (seconds of silence, newtons) and says whether
the grasp must stop, and why, in the words the summary and the terminal show. `GraspSession`
asks them every tick from the first closing step until the release:

- the watchdog: no force sample for more than `watchdog_s` and the jaws hold still (stale);
  with the board's port gone (unplugged) that is a stop at once, with the port still there
  only after `watchdog_grace_s` more (a busy machine's kernel may deliver its bytes late);
- the force limit: a reading at or above `force_limit_n` ends the squeeze;
- the squeeze's look-ahead: no step is taken that the last step's force rise, taken as 1.5x
  (the sponge stiffens as it goes), says would reach the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import SessionConfig

NEXT_STEP_RISE = 1.5  # the next step's force rise over the last one's


@dataclass(frozen=True)
class ForceSafety:
    """The limits (s, N) from a `SessionConfig`."""

    watchdog_s: float
    watchdog_grace_s: float
    force_limit_n: float

    @classmethod
    def of(cls, config: SessionConfig) -> ForceSafety:
        return cls(config.watchdog_s, config.watchdog_grace_s, config.force_limit_n)

    def stale(self, silent_s: float) -> bool:
        """The force is too old to move on (s since the last sample): hold the jaws still."""
        return silent_s > self.watchdog_s

    def watchdog_stop(self, silent_s: float, port_present: bool) -> str | None:
        """Why the grasp must stop after `silent_s` (s) without a sample, or None."""
        if not self.stale(silent_s):
            return None
        limit_s = self.watchdog_s + (self.watchdog_grace_s if port_present else 0.0)
        if silent_s <= limit_s:
            return None
        why = "the board's port is there" if port_present else "the board's port is gone"
        return (f"no force sample for {silent_s * 1000:.1f} ms "
                f"(limit {limit_s * 1000:.0f} ms: {why})")

    def limit_reached(self, peak_n: float) -> str | None:
        """Why the squeeze must end after a reading of `peak_n` (N), or None."""
        if peak_n < self.force_limit_n:
            return None
        return f"a reading of {peak_n:.2f} N reached the {self.force_limit_n:g} N limit"

    def next_step_too_far(self, force_n: float, force_before_n: float) -> str | None:
        """Why no further squeeze step is taken, at `force_n` (N) now and `force_before_n` (N)
        before the last step, or None."""
        predicted_n = force_n + NEXT_STEP_RISE * max(force_n - force_before_n, 0.0)
        if predicted_n < self.force_limit_n:
            return None
        return (f"force {force_n:.2f} N: the next step would reach {predicted_n:.2f} N of the "
                f"{self.force_limit_n:g} N limit")
