"""The object between the jaws: an eq. 7 sponge in series with the gripper's compliance.

The motor side of the jaw sits at x_motor (eq. 3 from the shaft angle). Past the sponge's
contact the gripper bends by F/k_g, so the jaw sits at x_jaw = x_motor - F/k_g and the sponge
pushes back with F = law(x_jaw - contact). The two are solved together by bisection on x_jaw
(the residual k_g (x_motor - x_jaw) - law(x_jaw - contact) falls monotonically in x_jaw).

A catalogue object's law (`Sponge.model`, `object_laws`) may have a memory: `object_contact`
solves the same way with the law's state frozen at the moment asked (the force still rises
with the compression then), and returns the state after it, which the caller keeps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..sim.sponge import Sponge

BISECTION_STEPS = 48  # 0.1 m / 2^48: far below a nanometre
MODEL_BISECTION_STEPS = 34  # 0.1 m / 2^34 = 6 pm; a model's law costs more to ask


@dataclass(frozen=True)
class GripContact:
    """The jaw travel x_jaw_m (m), the sponge's compression_m (m, 0 before contact) and the
    grasp force_n (N)."""

    x_jaw_m: float
    compression_m: float
    force_n: float


def sponge_contact(x_motor_m: float, t_s: float, sponge: Sponge,
                   k_g_n_per_m: float) -> GripContact:
    """The contact with the motor side at x_motor_m (m) at time t_s (s)."""
    if x_motor_m <= sponge.contact_m:
        return GripContact(x_motor_m, 0.0, 0.0)
    # Horner in plain floats: numpy's polyval costs ~15 us a call, and this runs ~50 000 times
    # per simulated second.
    coefficients = sponge.law_at(t_s).coefficients_si

    def law(compression_m: float) -> float:
        force = 0.0
        for c in coefficients:
            force = force * compression_m + c
        return max(0.0, force)

    compression = _series_compression(law, x_motor_m - sponge.contact_m, k_g_n_per_m,
                                      BISECTION_STEPS)
    return GripContact(sponge.contact_m + compression, compression, law(compression))


def _series_compression(law: Callable[[float], float], travel_m: float, k_g_n_per_m: float,
                        steps: int) -> float:
    """The compression (m) where the gripper's spring, pressed by the rest of travel_m (m),
    pushes as hard as the object's law: bisection, for the law need only rise."""
    low, high = 0.0, travel_m
    for _ in range(steps):
        mid = 0.5 * (low + high)
        if k_g_n_per_m * (travel_m - mid) > law(mid):
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def object_contact(x_motor_m: float, t_s: float, sponge: Sponge, state: Any,
                   k_g_n_per_m: float) -> tuple[GripContact, Any]:
    """The contact with the motor side at x_motor_m (m) at time t_s (s) for a sponge whose
    law is a model (`Sponge.model`) in state; and the model's state after it."""
    model = sponge.model
    if model is None:
        raise ValueError("object_contact needs a sponge with a model; use sponge_contact")
    if x_motor_m <= sponge.contact_m:
        return GripContact(x_motor_m, 0.0, 0.0), model.advance(state, t_s, 0.0)
    scale = sponge.scale_at(t_s)
    force = model.force_function(state, t_s)

    def scaled(compression_m: float) -> float:
        return scale * force(compression_m)
    law = force if scale == 1.0 else scaled  # one call less per step when undamaged

    compression = _series_compression(law, x_motor_m - sponge.contact_m, k_g_n_per_m,
                                      MODEL_BISECTION_STEPS)
    contact = GripContact(sponge.contact_m + compression, compression, law(compression))
    return contact, model.advance(state, t_s, compression)
