"""One simulated object as it truly is: a catalogue entry, its stiffness scale, its size and
its defect, and what a session is scored against.

A part's stiffness factor is its natural scale times its defect's factor (1 - fraction when
softer, 1 + fraction when harder); every force of its law is multiplied by it. Its size
offset (m) moves where the closing jaw meets it: a part wider by s is touched s earlier in
the jaw's travel (contact at the nominal contact minus s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .object_catalogue import DEFAULT_OBJECT, ObjectSpec, load_catalogue
from .object_laws import LoadingCurve, ObjectLaw, PolynomialLaw, law_from_parameters
from .sponge import Sponge

SOFTER, HARDER = "softer", "harder"
DEFECT_KINDS = (SOFTER, HARDER)


@dataclass(frozen=True)
class ObjectTruth:
    """spec: the catalogue entry; scale: the natural stiffness scale (1: nominal);
    size_offset_m: the size's offset from nominal (m, + wider); defect: SOFTER, HARDER or
    None; defect_fraction: by how much (0.3: 30 %), 0 without a defect."""

    spec: ObjectSpec
    scale: float = 1.0
    size_offset_m: float = 0.0
    defect: str | None = None
    defect_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"an object's scale must be positive, got {self.scale}")
        if not math.isfinite(self.size_offset_m):
            raise ValueError(f"an object's size offset must be finite, got {self.size_offset_m}")
        if self.defect is not None and self.defect not in DEFECT_KINDS:
            raise ValueError(f"defect {self.defect!r}: use one of {', '.join(DEFECT_KINDS)}")
        if not (math.isfinite(self.defect_fraction) and 0 <= self.defect_fraction < 1):
            raise ValueError(f"a defect fraction must be in [0, 1), got {self.defect_fraction}")

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def stiffness_factor(self) -> float:
        if self.defect == SOFTER:
            return self.scale * (1.0 - self.defect_fraction)
        if self.defect == HARDER:
            return self.scale * (1.0 + self.defect_fraction)
        return self.scale

    @property
    def law(self) -> ObjectLaw:
        """The part's own true law (the nominal one scaled by its stiffness factor)."""
        factor = self.stiffness_factor
        return self.spec.law if factor == 1.0 else self.spec.law.scaled(factor)

    def sponge(self, base: Sponge | None = None) -> Sponge:
        """The simulated object between the jaws: base's contact (the rig's nominal, 60 mm
        of travel by default) moved by the size, and the part's law. A polynomial goes in
        `Sponge.law`, the path the default sponge has always taken."""
        base = base or Sponge()
        contact_m = base.contact_m - self.size_offset_m
        law = self.law
        if isinstance(law, PolynomialLaw):
            return Sponge(law.curve, contact_m, base.change_time_s, base.change_factor)
        return Sponge(base.law, contact_m, base.change_time_s, base.change_factor, model=law)

    def to_json(self) -> dict[str, Any]:
        """What summary.json records under "object" (SI)."""
        return {"name": self.name, "source": self.spec.source or "catalogue",
                "scale": self.scale, "size_offset_m": self.size_offset_m,
                "defect": self.defect,
                "defect_fraction": self.defect_fraction if self.defect else None,
                "stiffness_factor": self.stiffness_factor,
                "law": self.spec.law.parameters_si()}


def sponge_from_document(document: dict[str, Any]) -> Sponge:
    """A sponge with the true law a summary's or truth document's "object" entry gives
    (`ObjectTruth.to_json`), for scoring; ValueError if it gives none."""
    law = law_from_parameters(document.get("law") or {})
    factor = float(document.get("stiffness_factor") or 1.0)
    law = law if factor == 1.0 else law.scaled(factor)
    if isinstance(law, PolynomialLaw):
        return Sponge(law.curve)
    return Sponge(model=law)


def default_object() -> ObjectTruth:
    """The catalogue's sponge (eq. 7), nominal."""
    return ObjectTruth(load_catalogue()[DEFAULT_OBJECT])


def scoring_curve(sponge: Sponge, t_s: Sequence[float],
                  compression_m: Sequence[float]) -> LoadingCurve:
    """What a session's fit is scored against (`r2`), from the true compression over time
    (s, m; in time order): the polynomial law itself, or the model's loading curve at the
    session's mean loading speed (contact to deepest compression)."""
    if sponge.model is None:
        return sponge.law
    compression = np.asarray(compression_m, dtype=float)
    times = np.asarray(t_s, dtype=float)
    touching = np.flatnonzero(compression > 0)
    deepest = int(np.argmax(compression)) if len(compression) else 0
    if not len(touching) or deepest <= touching[0]:
        return sponge.model.loading_curve(1.0, 1e-3)  # never squeezed: any speed will do
    duration_s = max(float(times[deepest] - times[touching[0]]), 1e-6)
    peak_m = float(compression[deepest])
    return sponge.model.loading_curve(peak_m / duration_s, peak_m)
