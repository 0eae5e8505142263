"""The object catalogue (`sim.object_catalogue`, `sim/objects.toml`) and its true laws
(`sim.object_laws`): loading, one-line errors, and each law's physics, solved in series with
the gripper's compliance as the simulated rigs do (`grasp_contact.object_contact`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffgrip.estimation.stiffness import PAPER_EQ7
from stiffgrip.sim.grasp_contact import object_contact
from stiffgrip.sim.object_catalogue import (
    ObjectCatalogueError,
    catalogue_from_text,
    load_catalogue,
    load_object_choice,
    load_object_file,
)
from stiffgrip.sim.object_laws import (
    ExponentialLaw,
    HysteresisLaw,
    PolynomialLaw,
    ViscoelasticLaw,
    law_from_parameters,
)
from stiffgrip.sim.object_truth import ObjectTruth, sponge_from_document
from stiffgrip.sim.sponge import Sponge

NAMES = ("sponge", "foam", "exponential", "viscoelastic", "hysteresis")
K_G_N_PER_M = 5000.0  # the rig's default gripper compliance


def test_the_catalogue_holds_the_five_objects_and_the_sponge_is_eq7() -> None:
    catalogue = load_catalogue()
    assert tuple(catalogue) == NAMES
    assert catalogue["sponge"].law == PolynomialLaw(PAPER_EQ7)
    assert isinstance(catalogue["exponential"].law, ExponentialLaw)
    assert isinstance(catalogue["viscoelastic"].law, ViscoelasticLaw)
    assert isinstance(catalogue["hysteresis"].law, HysteresisLaw)
    for spec in catalogue.values():
        assert spec.scale_sigma == 0.05 and spec.size_range_m == pytest.approx(5e-3)
        assert spec.softer == (0.2, 0.4) and spec.harder == (0.25, 0.5)
    assert catalogue["viscoelastic"].law.relaxation_time_s == 0.25
    # The TOML's units converted once: 5 N/cm -> 500 N/m, 2 mm -> 0.002 m.
    assert catalogue["exponential"].law.k_n_per_m == pytest.approx(500.0)
    assert catalogue["exponential"].law.c0_m == pytest.approx(2e-3)


def test_the_sponge_object_is_the_default_sponge_bit_for_bit() -> None:
    assert ObjectTruth(load_catalogue()["sponge"]).sponge() == Sponge()


def test_every_law_survives_its_truth_document() -> None:
    for name, spec in load_catalogue().items():
        truth = ObjectTruth(spec, scale=1.1, defect="softer", defect_fraction=0.3)
        rebuilt = sponge_from_document(truth.to_json())
        expected = truth.sponge()
        assert (rebuilt.model or rebuilt.law) == (expected.model or expected.law), name
        assert law_from_parameters(spec.law.parameters_si()) == spec.law


@pytest.mark.parametrize(("text", "expected"), [
    ("[a]\nlaw = \"cubic\"\n", "a.law = 'cubic': write one of 'polynomial'"),
    ("[a]\nlaw = \"polynomial\"\n", "a.law_n_per_cm = None: write 1 to 6 numbers"),
    ("[a]\nlaw = \"polynomial\"\nlaw_n_per_cm = [-1.0, 0.0, 0.0]\n",
     "the force must not fall as the compression grows"),
    ("[a]\nlaw = \"exponential\"\nk_n_per_cm = 5\n", "a.c0_mm is missing: write the e-fold"),
    ("[a]\nlaw = \"exponential\"\nk_n_per_cm = -5\nc0_mm = 2\n", "a.k_n_per_cm = -5: write"),
    ("[a]\nlaw = \"viscoelastic\"\ninstant_law_n_per_cm = [1.0, 0.0]\n"
     "equilibrium_ratio = 1.5\nrelaxation_time_s = 0.2\n", "a.equilibrium_ratio = 1.5"),
    ("[a]\nlaw = \"hysteresis\"\nloading_law_n_per_cm = [1.0, 0.0]\nunloading_exponent = 0\n",
     "a.unloading_exponent = 0"),
    ("[a]\nlaw = \"polynomial\"\nlaw_n_per_cm = [1.0, 0.0]\nsofter = [0.5, 0.2]\n",
     "a.softer = [0.5, 0.2]: write [low, high]"),
    ("[a]\nlaw = \"polynomial\"\nlaw_n_per_cm = [1.0, 0.0]\ntau = 1\n",
     "unknown key a.tau; allowed: description, law"),
    ("a = 1\n", "[a] must be a table"),
    ("[a\n", "is not valid TOML"),
    ("", "holds no object"),
])
def test_a_bad_catalogue_gives_one_line_naming_the_file_and_key(text: str,
                                                                expected: str) -> None:
    with pytest.raises(ObjectCatalogueError) as error:
        catalogue_from_text(text, "mine.toml")
    message = str(error.value)
    assert message.startswith("mine.toml") and expected in message
    assert "\n" not in message


def test_a_users_file_holds_one_object(tmp_path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("[stiff]\nlaw = \"polynomial\"\nlaw_n_per_cm = [0.0, 0.0, 20.0, 0.2]\n")
    spec = load_object_choice(str(path))
    assert spec.name == "stiff" and spec.source == str(path)
    assert spec.law == PolynomialLaw(PAPER_EQ7.from_cm_n((0.0, 0.0, 20.0, 0.2)))
    path.write_text(path.read_text() + "[other]\nlaw = \"polynomial\"\nlaw_n_per_cm = [1.0]\n")
    with pytest.raises(ObjectCatalogueError, match="holds 2 tables"):
        load_object_file(path)
    with pytest.raises(ObjectCatalogueError, match="give one of sponge, foam"):
        load_object_choice("granite")
    with pytest.raises(ObjectCatalogueError, match="cannot read the object file"):
        load_object_choice(str(tmp_path / "missing.toml"))


# ------------------------------------------------------------------------------ the physics
def _squeeze(law, times_s, motor_m, contact_m=0.06, k_g_n_per_m=K_G_N_PER_M):
    """The contact solve along a motor path: (t, compression, force) at each time."""
    sponge = Sponge(contact_m=contact_m, model=law)
    state = law.initial_state()
    rows = []
    for t, x in zip(times_s, motor_m, strict=True):
        contact, state = object_contact(x, t, sponge, state, k_g_n_per_m)
        rows.append((t, contact.compression_m, contact.force_n))
        # In series: the gripper bends by exactly the force over k_g (past the touch
        # force's step, where the jaw rests on the face with less than it).
        bend_force = k_g_n_per_m * max(0.0, x - contact_m - contact.compression_m)
        if bend_force > 0.5:
            assert contact.force_n == pytest.approx(bend_force, rel=1e-6)
    return np.array(rows)


@pytest.mark.parametrize("name", NAMES)
def test_every_law_loads_monotonically(name: str) -> None:
    law = load_catalogue()[name].law
    t = np.linspace(0.0, 5.0, 501)
    rows = _squeeze(law, t, 0.06 + 0.01 * t / 5.0)  # the motor 10 mm past the face in 5 s
    compression, force = rows[:, 1], rows[:, 2]
    assert np.all(np.diff(compression) >= -1e-12)
    if law.stateful and law.kind == "viscoelastic":
        # Its touch force relaxes while the compression is still tiny: only past 0.5 mm
        # does the loading outrun the relaxation.
        force = force[compression > 5e-4]
    assert np.all(np.diff(force) >= -1e-9)
    assert force[-1] > 5.0 and compression[-1] > 2e-3  # a real squeeze, not a rigid stop


@pytest.mark.parametrize(("k_g_n_per_m", "tolerance"), [(K_G_N_PER_M, 0.04), (1e6, 0.01)])
def test_the_standard_linear_solid_relaxes_in_series_as_documented(k_g_n_per_m: float,
                                                                   tolerance: float) -> None:
    law = load_catalogue()["viscoelastic"].law
    ramp_s, hold_s, dt = 0.5, 1.5, 1e-3
    t = np.arange(0.0, ramp_s + hold_s, dt)
    motor = 0.06 + 0.005 * np.minimum(t, ramp_s) / ramp_s  # then the motor holds still
    if k_g_n_per_m < 1e5:
        motor = 0.06 + 0.008 * np.minimum(t, ramp_s) / ramp_s
    rows = _squeeze(law, t, motor, k_g_n_per_m=k_g_n_per_m)
    hold = rows[t > ramp_s + 0.02]
    final = hold[-1, 2]
    apparent = law.series_relaxation_time_s(float(hold[0, 1]), k_g_n_per_m)
    early = hold[hold[:, 0] < hold[0, 0] + apparent]  # one time constant of the hold
    measured = -1.0 / np.polyfit(early[:, 0], np.log(early[:, 2] - final), 1)[0]
    # The jaw creeps in as the force falls (the gripper unbends): the force relaxes slower
    # than tau, as series_relaxation_time_s says; undone with it, tau comes back.
    assert measured == pytest.approx(apparent, rel=tolerance)
    recovered = measured * law.relaxation_time_s / apparent
    assert recovered == pytest.approx(law.relaxation_time_s, rel=tolerance)
    if k_g_n_per_m < 1e5:
        assert apparent > 1.2 * law.relaxation_time_s  # the rig's compliance matters
    assert hold[0, 2] > 1.1 * final  # it did relax
    # Fully relaxed at a fixed compression the force is g F_e.
    c = hold[-1, 1]
    assert final == pytest.approx(law.equilibrium_ratio * law.instant_force_n(c), rel=0.01)


def test_the_standard_linear_solid_recovers_tau_exactly_at_a_fixed_compression() -> None:
    law = ViscoelasticLaw(PAPER_EQ7, 0.5, 0.3)
    state = law.advance(law.initial_state(), 0.0, 0.0)
    state = law.advance(state, 0.001, 4e-3)  # a step
    t = np.linspace(0.01, 1.0, 100)
    force = np.array([law.force_at(state, 0.001 + dt, 4e-3) for dt in t])
    relaxed = 0.5 * law.instant_force_n(4e-3)
    slope = np.polyfit(t, np.log(force - relaxed), 1)[0]
    assert -1.0 / slope == pytest.approx(0.3, rel=1e-6)


def test_the_hysteresis_unloads_below_its_loading_curve() -> None:
    law = load_catalogue()["hysteresis"].law
    t = np.linspace(0.0, 6.0, 601)
    motor = 0.06 + 0.01 * np.where(t < 3.0, t / 3.0, 2.0 - t / 3.0)  # in and back out
    rows = _squeeze(law, t, motor)
    loading, unloading = rows[t < 3.0], rows[t > 3.0]
    peak = rows[:, 1].max()
    probe = np.linspace(0.2, 0.9, 8) * peak
    loading_force = np.interp(probe, loading[:, 1], loading[:, 2])
    order = np.argsort(unloading[:, 1])
    unloading_force = np.interp(probe, unloading[order, 1], unloading[order, 2])
    assert np.all(unloading_force < 0.9 * loading_force)
    np.testing.assert_allclose(unloading_force, law.unloading_force_n(probe, peak), rtol=2e-3)
    # Free again, it has recovered: the next squeeze loads along the loading curve.
    assert law.advance(law.advance(law.initial_state(), 0, 4e-3), 1, 0.0).max_compression_m == 0


def test_defects_and_scale_multiply_every_force() -> None:
    spec = load_catalogue()["exponential"]
    nominal = ObjectTruth(spec).law
    softer = ObjectTruth(spec, scale=1.1, defect="softer", defect_fraction=0.3)
    assert softer.stiffness_factor == pytest.approx(0.77)
    harder = ObjectTruth(spec, scale=1.0, defect="harder", defect_fraction=0.5)
    for c in (1e-3, 3e-3, 5e-3):
        base = nominal.force_at(None, 0.0, c)
        assert softer.law.force_at(None, 0.0, c) == pytest.approx(0.77 * base)
        assert harder.law.force_at(None, 0.0, c) == pytest.approx(1.5 * base)
    # A part 3 mm wider is met 3 mm sooner in the jaw's travel.
    assert ObjectTruth(spec, size_offset_m=3e-3).sponge().contact_m == pytest.approx(0.057)
    assert math.isclose(ObjectTruth(spec).sponge().contact_m, Sponge().contact_m)
