"""A reference learned from good parts, its refusals, its file, and the verdicts against it,
off-line and on-line, on fast sessions of good and 30 %-softer parts."""

from __future__ import annotations

import dataclasses

import pytest

from inspection_runs import build_runs, good
from stiffgrip.inspection.errors import InspectionError, ReferenceRefused
from stiffgrip.inspection.features import FORCE, SLOPE, extract_features
from stiffgrip.inspection.online import OnlineInspector, replay_online
from stiffgrip.inspection.reference import learn_reference
from stiffgrip.inspection.reference_file import read_reference, write_reference
from stiffgrip.inspection.run_data import SQUEEZE
from stiffgrip.inspection.verdict import judge
from stiffgrip.session.record.run_reading import read_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return build_runs(tmp_path_factory)


@pytest.fixture(scope="module")
def features(runs):
    return {name: extract_features(read_run(folder)) for name, folder in runs.items()}


@pytest.fixture(scope="module")
def teachers(runs, features):
    return [features[folder.name] for folder in good(runs)[:4]]


@pytest.fixture(scope="module")
def reference(teachers):
    return learn_reference(teachers, min_parts=4)


def test_the_reference_holds_the_parts_mean_and_limits_around_it(reference, teachers) -> None:
    force = reference.tolerances[FORCE]
    values = [part.scalars[FORCE].value for part in teachers]
    assert force.mean == pytest.approx(sum(values) / len(values))
    assert force.lower < min(values) and max(values) < force.upper
    assert force.upper - force.lower < 0.3 * force.mean  # narrow enough to see 30 % softer
    assert SLOPE in reference.tolerances
    assert set(reference.not_used) == {"relaxation_time_s", "hysteresis"}
    envelope = reference.envelope
    assert (envelope.lower_n < envelope.mean_n).all() and (envelope.mean_n < envelope.upper_n
                                                           ).all()
    assert reference.object_name == "sponge"
    assert reference.runs == tuple(part.source for part in teachers)


def test_too_few_parts_are_refused(teachers) -> None:
    with pytest.raises(ReferenceRefused, match=r"4 good part.* at least 5 are needed"):
        learn_reference(teachers)
    with pytest.raises(ReferenceRefused, match="give 3 or more"):
        learn_reference(teachers, min_parts=2)


def test_a_part_that_disagrees_is_refused_and_named(teachers, features) -> None:
    with pytest.raises(ReferenceRefused, match="parts disagree") as refused:
        learn_reference([*teachers, features["soft-11"]])
    assert "soft-11" in str(refused.value) and "good-1" not in str(refused.value)
    assert "\n" not in str(refused.value)


def test_parts_of_two_objects_are_refused(teachers) -> None:
    foam = dataclasses.replace(teachers[0], object_name="foam", source="runs/foam-1")
    with pytest.raises(ReferenceRefused, match=r"different objects.*foam: runs/foam-1"):
        learn_reference([*teachers, foam], min_parts=4)


def test_the_reference_file_reads_back_as_written(reference, tmp_path) -> None:
    path = write_reference(tmp_path / "ref.toml", reference)
    again = read_reference(path)
    assert again.tolerances == reference.tolerances
    assert again.settings.matches(reference.settings) and again.object_name == "sponge"
    assert (again.envelope.lower_n == reference.envelope.lower_n).all()
    assert again.runs == reference.runs


@pytest.mark.parametrize(("text", "message"), [
    ("not toml [", "not valid TOML"),
    ('format = "other"', "not a stiffgrip reference"),
])
def test_a_file_that_is_no_reference_is_one_line(text, message, tmp_path) -> None:
    path = tmp_path / "ref.toml"
    path.write_text(text)
    with pytest.raises(InspectionError, match=message) as refused:
        read_reference(path)
    assert "\n" not in str(refused.value)


def test_a_damaged_key_is_named(reference, tmp_path) -> None:
    path = write_reference(tmp_path / "ref.toml", reference)
    text = path.read_text().replace("lower = ", 'lower = "x" #', 1)
    path.write_text(text)
    with pytest.raises(InspectionError, match=r"tolerances\.force_at_compression\.lower must be"):
        read_reference(path)


def test_a_held_out_good_part_is_ok(reference, features, runs) -> None:
    verdict = judge(features[good(runs)[4].name], reference)
    assert verdict.ok and verdict.reasons == []
    assert verdict.to_json()["verdict"] == "ok"


@pytest.mark.parametrize("name", ["soft-11", "soft-12"])
def test_a_30_percent_softer_part_is_nok_with_the_reason(reference, features, name) -> None:
    verdict = judge(features[name], reference)
    assert not verdict.ok
    data = verdict.to_json()
    assert data["verdict"] == "nok"
    force = data["features"][FORCE]
    assert not force["ok"] and force["value"] < force["lower"]
    assert any(reason.startswith(FORCE) and "below the limits" in reason
               for reason in verdict.reasons)


def test_a_run_of_another_object_is_refused(reference, features, runs) -> None:
    foam = dataclasses.replace(features[good(runs)[4].name], object_name="foam")
    with pytest.raises(InspectionError, match="grasped a 'foam', the reference is for 'sponge'"):
        judge(foam, reference)


def test_on_line_a_good_part_is_ok_and_a_softer_one_nok_sooner(reference, runs) -> None:
    held_out = read_run(good(runs)[4])
    ok = replay_online(held_out, reference)
    assert ok.verdict == "ok" and ok.certain
    # Certain once the squeeze has passed the feature compression (and its lookahead) ...
    assert ok.compression_m >= reference.settings.compression_m
    squeeze_end = held_out.phase_span(SQUEEZE)[1]
    assert held_out.contact_t_s < ok.t_s < squeeze_end
    for name in ("soft-11", "soft-12"):
        soft = read_run(runs[name])
        nok = replay_online(soft, reference)
        assert nok.verdict == "nok" and nok.certain
        # ... and a 30 % softer part is out of the envelope well before it.
        assert nok.compression_m < reference.settings.compression_m
        assert nok.t_s - soft.contact_t_s < ok.t_s - held_out.contact_t_s
        assert any("outside" in reason for reason in nok.reasons)


def test_an_undecided_squeeze_ends_with_a_verdict_marked_not_certain(reference, runs) -> None:
    run = read_run(good(runs)[4])
    inspector = OnlineInspector(reference)
    squeeze = run.phase_samples(SQUEEZE)
    for t_s, c_m, f_n in zip(squeeze.t_s[:60], squeeze.compression_m[:60],
                             squeeze.force_n[:60], strict=True):
        assert inspector.observe(t_s, c_m, f_n) is None  # below the feature compression
    verdict = inspector.finish(float(squeeze.t_s[59]))
    assert verdict.verdict == "nok" and not verdict.certain
    assert any("not reached" in reason for reason in verdict.reasons)
