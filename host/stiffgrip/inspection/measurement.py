"""A feature's value with its uncertainty, or why it was not measured."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Measurement:
    """value (SI, the feature's unit) and sigma (its standard deviation; 0 when the run gives
    no spread, e.g. a constant quantised force); both None when not measured, and then why
    says why (one sentence)."""

    value: float | None
    sigma: float | None = None
    why: str = ""

    @property
    def measured(self) -> bool:
        return self.value is not None

    @classmethod
    def missing(cls, why: str) -> Measurement:
        return cls(None, None, why)
