"""`stiffgrip experiment <name>`: the paper's experiments, each writing JSON and PNG into a run
folder.

    stiffgrip experiment fusion [--runs 200] [--seed 0] [--out DIR] [--overwrite] [--config FILE]
    stiffgrip experiment sweep  [--runs 50]  [--seed 0] [--out DIR] [--overwrite] [--config FILE]
    stiffgrip experiment stiffness [--seed 0] [--out DIR] [--overwrite]
    stiffgrip experiment reach [--trials 100] [--seed 0] [--backend emulator] [--out DIR]

--out follows the run-folder policy (host/docs/cli.md): the files appear only once all are
written, a folder that holds files is refused unless --overwrite (which replaces it whole), and
an interrupted experiment leaves nothing behind. Without --out the run goes to out/<name>, or
out/<name>-2, -3 ... when that is taken.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..argument_types import number, seed
from ..estimation.config import ConfigError, EstimationConfig, load_config
from ..experiments import fusion, reach, stiffness, sweep
from ..run_folders import StagedFolder, fresh_folder
from . import arguments
from .errors import CliError

DEFAULT_PARENT = Path("out")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = arguments.add_command(
        subparsers, "experiment", description=__doc__,
        help="reproduce the paper's experiments (JSON and PNG to --out)")
    group = parser.add_subparsers(dest="experiment", required=True)

    fusion_parser = _experiment_parser(
        group, fusion, "Fig. 6: image, encoder and fused errors against the Cramer-Rao bound "
        "(Monte Carlo)")
    _runs_and_config(fusion_parser, runs=200, runs_help="Monte-Carlo runs")
    fusion_parser.set_defaults(handler=_fusion)

    sweep_parser = _experiment_parser(
        group, sweep, "Fig. 7: the 10 cm sweep with quantisation, camera offset and gripper "
        "bending, every variant")
    _runs_and_config(sweep_parser, runs=50, runs_help="noise draws")
    sweep_parser.set_defaults(handler=_sweep)

    stiffness_parser = _experiment_parser(
        group, stiffness, "on-line stiffness fit of a simulated sponge (Figs. 8-9) and damage "
        "detection")
    stiffness_parser.set_defaults(handler=_stiffness)

    reach_parser = _experiment_parser(
        group, reach, "PBVS reach from random poses to random targets")
    reach_parser.add_argument("--trials", type=number(int, at_least=1), default=100,
                              help="trials (default 100)")
    reach_parser.add_argument("--backend", choices=reach.BACKENDS, default="emulator",
                              help="the real driver on the bus emulator, or an ideal arm")
    reach_parser.set_defaults(handler=_reach)


def _experiment_parser(group: argparse._SubParsersAction, module: Any,
                       help_text: str) -> argparse.ArgumentParser:
    """A sub-command with the options every experiment takes: --seed, --out, --overwrite."""
    parser = arguments.add_command(group, module.NAME, help=help_text, description=module.__doc__)
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    arguments.add_run_folder(parser, f"{module.NAME}.json and its plots",
                             default=f"{DEFAULT_PARENT / module.NAME}, or -2, -3 ... when taken",
                             path_type=Path)
    return parser


def _runs_and_config(parser: argparse.ArgumentParser, runs: int, runs_help: str) -> None:
    parser.add_argument("--runs", type=number(int, at_least=1), default=runs,
                        help=f"{runs_help} (default {runs})")
    parser.add_argument("--config", type=Path,
                        help="estimation config TOML (host/docs/estimation.md; default: the "
                        "paper's rig)")


def _config(args: argparse.Namespace) -> EstimationConfig | None:
    try:
        return load_config(args.config) if args.config else None
    except ConfigError as error:
        raise CliError(str(error)) from None


def _in_run_folder(args: argparse.Namespace, name: str,
                   work: Callable[[Path], dict[str, Any]]) -> tuple[dict[str, Any], Path]:
    """Run `work(folder)` in a staged run folder and put it in place; (result, final folder).
    The folder is checked before any work; bad input found on the way is a CliError."""
    out = args.out if args.out is not None else fresh_folder(DEFAULT_PARENT, name)
    staged = StagedFolder(out, overwrite=args.overwrite)
    with staged:  # leaving it early (an error, Ctrl-C) drops the partial run
        try:
            result = work(staged.path)
        except ValueError as error:  # an input the experiment cannot run with
            raise CliError(str(error)) from None
        final = staged.commit()
    return result, final


def _fusion(args: argparse.Namespace) -> int:
    config = _config(args)
    result, folder = _in_run_folder(args, fusion.NAME, lambda out: fusion.run_fusion(
        runs=args.runs, seed=args.seed, config=config, out_dir=out))
    print(f"fusion: RMSE image {result['rmse_image_m'] * 1e3:.4f} mm, encoder "
          f"{result['rmse_encoder_m'] * 1e3:.4f} mm, fused {result['rmse_fused_m'] * 1e3:.4f} mm, "
          f"PCRB {result['pcrb_rmse_m'] * 1e3:.4f} mm; NEES {result['nees_mean']:.3f} in "
          f"[{result['nees_band'][0]:.3f}, {result['nees_band'][1]:.3f}]; wrote {folder}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    config = _config(args)
    result, folder = _in_run_folder(args, sweep.NAME, lambda out: sweep.run_sweep(
        runs=args.runs, seed=args.seed, config=config, out_dir=out))
    summary = ", ".join(f"{name} {result[f'rmse_{name}_m'] * 1e3:.3f}"
                        for name in ("image", "encoder", "fused", *sweep.BEYOND_PAPER))
    print(f"sweep: RMSE (mm) {summary}; best {result['best_variant']} at "
          f"{result['best_variant_over_best_single_sensor']:.3f} x the best single sensor; "
          f"wrote {folder}")
    return 0


def _stiffness(args: argparse.Namespace) -> int:
    result, folder = _in_run_folder(args, stiffness.NAME, lambda out: stiffness.run_stiffness(
        seed=args.seed, out_dir=out))
    print(f"coefficients [c3, c2, c1, c0] (N/cm^k): "
          f"{', '.join(f'{c:.4f}' for c in result['coefficients_cm_n'])}")
    print(f"R^2 {result['r2']:.4f}; max curve error {result['max_curve_error_n']:.3f} N "
          f"({100 * result['max_curve_error_rel']:.2f} % of the range's force)")
    delay = result["change_delay_s"]
    print(f"30 % drop detected: {result['change_detected']}"
          + (f" after {delay:.2f} s" if delay is not None else "")
          + f"; false alarms: {result['false_alarms']}")
    print(f"wrote {folder / (stiffness.NAME + '.json')}")
    return 0


def _reach(args: argparse.Namespace) -> int:
    summary, folder = _in_run_folder(args, reach.NAME, lambda out: reach.run_reach(
        args.trials, args.seed, args.backend, out))
    print(f"reach: success {summary['success_rate']:.0%}, median "
          f"{summary['median_iterations']:g} iterations, max final error "
          f"{summary['max_final_error_m'] * 1000:.2f} mm -> {folder / (reach.NAME + '.json')}")
    return 0
