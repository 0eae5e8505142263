"""`stiffgrip inspect`: a part's verdict (ok or nok) against a learned reference.

    stiffgrip inspect runs/part-17 --reference sponge-ref.toml
    stiffgrip inspect runs/part-17 --reference sponge-ref.toml --json runs/part-17/verdict.json
    stiffgrip inspect runs/part-17 --reference sponge-ref.toml --online

The verdict JSON (host/docs/inspection.md) holds ok or nok, each feature with its value,
sigma, limits and reason, and the reasons for a nok; it is printed, or written to --json
(refused if it exists, unless --overwrite) with a one-line summary printed. --online adds
what the on-line decision would have said during the run's squeeze, and when.

Exit status: 0 ok, 1 nok, 2 the inspection could not be made (not a run folder, a run with
no squeeze to fit, a reference that is not one or is for another object, bad usage).
"""

from __future__ import annotations

import argparse
import json

from ..inspection.errors import InspectionError
from ..inspection.features import extract_features
from ..inspection.online import replay_online
from ..inspection.reference_file import read_reference
from ..inspection.verdict import check_object, judge
from ..run_folders import check_out_file, write_file_whole
from ..session.record.run_reading import read_run
from . import arguments
from .errors import CliError

EXIT_OK = 0
EXIT_NOK = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(subparsers, "inspect", description=__doc__,
                                   help="a part's verdict against a learned reference")
    parser.add_argument("run", metavar="RUN_DIR", help="the session's run folder")
    parser.add_argument("--reference", required=True, metavar="FILE",
                        help="the reference TOML (stiffgrip reference learn)")
    parser.add_argument("--json", metavar="FILE", help="write the verdict JSON here")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --json")
    parser.add_argument("--online", action="store_true",
                        help="add the on-line decision the squeeze would have given")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.json is not None:
        check_out_file(args.json, overwrite=args.overwrite, option="--json")
    try:
        reference = read_reference(args.reference)
        data = read_run(args.run)
        check_object(data.object_name, data.source, reference)
        verdict = judge(extract_features(data, reference.settings), reference)
        online = replay_online(data, reference) if args.online else None
    except InspectionError as error:
        raise CliError(str(error)) from None
    result = verdict.to_json(str(args.reference))
    if online is not None:
        result["online"] = online.to_json()
        if data.contact_t_s is not None:
            result["online"]["contact_to_verdict_s"] = online.t_s - data.contact_t_s
    text = json.dumps(result, indent=2) + "\n"
    if args.json is None:
        print(text, end="")
    else:
        try:
            write_file_whole(args.json, lambda path: path.write_text(text, encoding="utf-8"))
        except OSError as error:
            raise CliError(f"cannot write {args.json}: {error.strerror or error}; give another "
                           "--json") from None
        reasons = "; ".join(verdict.reasons)
        print(f"{verdict.verdict}: {args.run}" + (f" ({reasons})" if reasons else "")
              + f"; written to {args.json}")
    return EXIT_OK if verdict.ok else EXIT_NOK
