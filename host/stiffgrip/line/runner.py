"""The simulated line (`run_line`; host/docs/line.md).

1. The parts: `sim.population.sample_parts(objects, seed, object, population)`; part k is
   drawn from (seed, k).
2. The reference: the one given, checked to be for the line's object; or one learned from the
   first `learn_from` parts the truth flags good (as a person flags known-good parts), each
   grasped plainly (a full squeeze, no verdict) into learning/NNNN, and written to
   reference.toml.
3. Every other part grasped as a full session with the on-line verdict
   (`session --reference`), each into parts/NNNN. A learning part is not grasped again: its
   verdict is replayed from its learning run (`parts.replayed_verdict`), which is what a
   second grasp would decide, bit for bit.
4. results.sqlite, line.json and line.html.

The grasps run in `workers` processes (1: in this one). Each part's session is seeded by its
own truth and a worker keeps nothing between parts, so the results do not depend on the
number of workers; they come back, and are reported, in part order.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..inspection.errors import InspectionError
from ..inspection.features import FORCE, UNITS, FeatureSettings
from ..inspection.reference import DEFAULT_FALSE_REJECT_RISK, Reference, learn_reference
from ..inspection.reference_file import write_reference
from ..inspection.verdict import check_object
from ..sim.object_catalogue import ObjectSpec, load_object_choice
from ..sim.population import DEFAULT_POPULATION, PartTruth, Population, sample_parts
from .dashboard import render_dashboard
from .database import part_row, write_database
from .parts import PartJob, PartResult, grasp_part, replayed_verdict
from .statistics import GOOD, PartOutcome, control_chart, line_figures

DEFAULT_LEARN_FROM = 40  # host/docs/line.md: 12 parts estimate a spread to +-21 %, 40 to +-11 %
SMALLEST_LEARN_FROM = 5  # the reference's own minimum (`inspection.reference`)
RESULTS = "results.sqlite"
FIGURES = "line.json"
DASHBOARD = "line.html"
REFERENCE = "reference.toml"
MAIN_FEATURE = FORCE


class LineError(ValueError):
    """The line cannot run as asked; the message says why and what to do, in one line."""


@dataclass(frozen=True)
class LineSettings:
    """objects: parts on the line; seed: the population's; object: a catalogue name, file or
    spec (None: the sponge); learn_from: good parts to learn a reference from (when none is
    given); false_reject_risk: the learned reference's; features: how features are taken;
    workers: processes that grasp."""

    objects: int
    seed: int = 0
    object: ObjectSpec | str | None = None
    population: Population = DEFAULT_POPULATION
    learn_from: int = DEFAULT_LEARN_FROM
    false_reject_risk: float = DEFAULT_FALSE_REJECT_RISK
    features: FeatureSettings = field(default_factory=FeatureSettings)
    workers: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.objects, bool) or self.objects < 1:
            raise LineError(f"a line of {self.objects} parts: give 1 or more")
        if self.seed < 0:
            raise LineError(f"seed {self.seed}: give 0 or more")
        if self.learn_from < SMALLEST_LEARN_FROM:
            raise LineError(f"a reference from {self.learn_from} good part(s): at least "
                            f"{SMALLEST_LEARN_FROM} are needed; give more")
        if self.workers < 1:
            raise LineError(f"{self.workers} workers: give 1 or more")


@dataclass(frozen=True)
class LineResult:
    """The line's figures (line.json), its rows (results.sqlite's parts table), the
    reference it judged against and where that came from."""

    figures: dict[str, Any]
    rows: list[dict[str, Any]]
    reference: Reference
    reference_path: str


Progress = Callable[[PartResult, int], object]


@contextmanager
def _grasping(workers: int) -> Iterator[Callable[[Sequence[PartJob]], Iterator[PartResult]]]:
    """A map of `grasp_part` over jobs, in their order: in this process, or in workers."""
    if workers == 1:
        yield lambda jobs: map(grasp_part, jobs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        yield lambda jobs: pool.map(grasp_part, jobs)


def learning_parts(parts: Sequence[PartTruth], count: int) -> list[PartTruth]:
    """The first count parts the truth flags good; LineError when the line has fewer."""
    good = [part for part in parts if part.defect is None][:count]
    if len(good) < count:
        raise LineError(f"the line's {len(parts)} parts hold {len(good)} good one(s), fewer "
                        f"than the {count} to learn a reference from; give more --objects or "
                        "a smaller --learn-from")
    return good


def _learn(grasp: Callable[[Sequence[PartJob]], Iterator[PartResult]],
           good: Sequence[PartTruth], settings: LineSettings, out_dir: Path
           ) -> tuple[Reference, dict[int, tuple[PartResult, Path]]]:
    """The reference, and each learning part's plain grasp with its run folder."""
    jobs = [PartJob(part, out_dir / "learning" / f"{part.index:04d}",
                    f"learning/{part.index:04d}", None, "", settings.features)
            for part in good]
    grasped: dict[int, tuple[PartResult, Path]] = {}
    for job, result in zip(jobs, grasp(jobs), strict=True):
        if result.features is None:
            raise LineError(f"the learning part {result.part.index} ({result.name}) gave no "
                            f"features: {result.features_why}")
        grasped[result.part.index] = (result, job.folder)
    try:
        reference = learn_reference([result.features for result, _ in grasped.values()],
                                    false_reject_risk=settings.false_reject_risk,
                                    min_parts=len(good))
    except InspectionError as error:
        raise LineError(f"no reference from the first {len(good)} good parts: {error}"
                        ) from None
    return reference, grasped


def run_line(settings: LineSettings, out_dir: Path, reference: Reference | None = None,
             reference_path: str = "", progress: Progress | None = None) -> LineResult:
    """Run the line into out_dir (an empty folder; module docstring); reference: judge
    against it (None: learn one). progress(result, objects) after each part, in part order.
    LineError, one line, when it cannot run as asked."""
    try:
        spec = (settings.object if isinstance(settings.object, ObjectSpec)
                else load_object_choice(settings.object))
    except ValueError as error:
        raise LineError(f"object {settings.object}: {error}") from None
    parts = sample_parts(settings.objects, settings.seed, spec, settings.population)
    if reference is not None:
        try:
            check_object(spec.name, "this line", reference)
        except InspectionError as error:
            raise LineError(str(error)) from None
    out_dir = out_dir.resolve()
    learning: dict[int, tuple[PartResult, Path]] = {}
    with _grasping(settings.workers) as grasp:
        if reference is None:
            good = learning_parts(parts, settings.learn_from)
            reference, learning = _learn(grasp, good, settings, out_dir)
            reference_path = REFERENCE
            write_reference(out_dir / REFERENCE, reference)
        jobs = [PartJob(part, out_dir / "parts" / f"{part.index:04d}",
                        f"parts/{part.index:04d}", reference, reference_path,
                        reference.settings) for part in parts if part.index not in learning]
        grasped = iter(grasp(jobs))
        results = []
        for part in parts:
            if part.index in learning:
                result = replayed_verdict(*learning[part.index], reference, reference_path)
            else:
                result = next(grasped)
            results.append(result)
            if progress is not None:
                progress(result, settings.objects)
    learned = set(learning)
    rows = [part_row(result, result.part.index in learned) for result in results]
    figures = line_figures([PartOutcome(row["defect"] or GOOD, row["verdict"],
                                        row["contact_to_verdict_s"]) for row in rows])
    tolerance = reference.tolerances[MAIN_FEATURE]
    chart = control_chart([(row["part_index"], row[MAIN_FEATURE]) for row in rows
                           if row[MAIN_FEATURE] is not None],
                          tolerance.mean, tolerance.spread, tolerance.lower, tolerance.upper)
    figures = {**figures, "cpk": chart.cpk, "main_feature": MAIN_FEATURE,
               "seed": settings.seed, "object": spec.name, "reference": reference_path,
               "learned_from": sorted(learned)}
    write_database(out_dir / RESULTS, rows, {
        "seed": settings.seed, "objects": settings.objects, "object": spec.name,
        "reference": reference_path, "learned": int(bool(learned)),
        "false_reject_risk": reference.false_reject_risk,
        "compression_m": reference.settings.compression_m})
    (out_dir / FIGURES).write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
    title = f"stiffgrip line: {settings.objects} {spec.name} parts, seed {settings.seed}"
    (out_dir / DASHBOARD).write_text(
        render_dashboard(title, figures, chart, MAIN_FEATURE, UNITS[MAIN_FEATURE], rows),
        encoding="utf-8")
    return LineResult(figures, rows, reference, reference_path)
