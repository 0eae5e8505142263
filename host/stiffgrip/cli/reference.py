"""`stiffgrip reference learn`: a reference learned from sessions on good parts.

    stiffgrip reference learn runs/good-1 runs/good-2 ... --out sponge-ref.toml
    stiffgrip reference learn runs/good-* --out ref.toml --min-parts 8 --compression-mm 3

Each RUN_DIR is a session's run folder. The reference holds the mean loading curve and its
envelope, and each feature's tolerance (host/docs/inspection.md), with the object's name and
the runs it came from. It is refused, with the reason in one line and nothing written, when
there are fewer runs than --min-parts (default 5), when they are of different objects, when
one disagrees with the others (named), or when --out exists (unless --overwrite).
"""

from __future__ import annotations

import argparse

from ..inspection.errors import InspectionError
from ..inspection.features import DEFAULT_COMPRESSION_M, FeatureSettings, extract_features
from ..inspection.reference import (
    DEFAULT_FALSE_REJECT_RISK,
    DEFAULT_MIN_PARTS,
    SMALLEST_MIN_PARTS,
    Reference,
    learn_reference,
)
from ..inspection.reference_file import write_reference
from ..run_folders import check_out_file, write_file_whole
from ..session.record.run_reading import read_run
from . import arguments
from .errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("reference", help="learn a reference from good parts")
    actions = parser.add_subparsers(dest="action", required=True)
    learn = arguments.add_command(actions, "learn", description=__doc__,
                                  help="learn a reference from sessions on good parts")
    learn.add_argument("runs", nargs="+", metavar="RUN_DIR",
                       help="the run folders of sessions on good parts")
    learn.add_argument("--out", required=True, metavar="FILE",
                       help="the reference TOML file to write")
    learn.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    learn.add_argument("--min-parts", type=arguments.number(int, at_least=SMALLEST_MIN_PARTS),
                       default=DEFAULT_MIN_PARTS, metavar="N",
                       help=f"refuse fewer runs than this (default {DEFAULT_MIN_PARTS})")
    learn.add_argument("--compression-mm", type=arguments.number(above=0), metavar="MM",
                       default=DEFAULT_COMPRESSION_M * 1e3,
                       help="where force and slope are taken (default "
                            f"{DEFAULT_COMPRESSION_M * 1e3:g} mm)")
    learn.add_argument("--risk", type=arguments.number(above=0, at_most=0.25), metavar="P",
                       default=DEFAULT_FALSE_REJECT_RISK,
                       help="the false-reject risk the tolerances are set for (default "
                            f"{DEFAULT_FALSE_REJECT_RISK:g})")
    learn.set_defaults(handler=run_learn)


def run_learn(args: argparse.Namespace) -> int:
    check_out_file(args.out, overwrite=args.overwrite)
    try:
        settings = FeatureSettings(compression_m=args.compression_mm / 1e3)
        parts = [extract_features(read_run(folder), settings) for folder in args.runs]
        reference = learn_reference(parts, false_reject_risk=args.risk,
                                    min_parts=args.min_parts)
    except InspectionError as error:
        raise CliError(f"refused: {error}") from None
    try:
        write_file_whole(args.out, lambda path: write_reference(path, reference))
    except OSError as error:
        raise CliError(f"cannot write {args.out}: {error.strerror or error}; give another "
                       "--out") from None
    print(describe(reference, args.out))
    return 0


def describe(reference: Reference, out: str) -> str:
    """One line: what was learned and where it went."""
    tolerances = "; ".join(
        f"{name} {t.mean:.4g} in [{t.lower:.4g}, {t.upper:.4g}]"
        + ("" if t.unit == "1" else f" {t.unit}") for name, t in reference.tolerances.items())
    unused = ", ".join(reference.not_used) or "none"
    return (f"learned a reference for {reference.object_name!r} from {len(reference.runs)} "
            f"parts at {reference.settings.compression_m * 1e3:g} mm: {tolerances}; the curve "
            f"at {len(reference.envelope.compression_m)} points; not used: {unused}; "
            f"written to {out}")
