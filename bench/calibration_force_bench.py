"""Run `stiffgrip calibrate force --sim` over 20 seeds: held-out error and hysteresis error.

    .venv/bin/python bench/calibration_force_bench.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import time

from stiffgrip.calibration.simulated import run_simulated


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=20)
    seeds = range(parser.parse_args().seeds)
    worst_error, worst_h = 0.0, 0.0
    start = time.perf_counter()
    for seed in seeds:
        result, s = run_simulated(seed)
        worst_error = max(worst_error, s["max_error_rel_fs"])
        worst_h = max(worst_h, abs(s["hysteresis_error_rel"]))
        print(f"seed {seed:2d} {result.fit.name:36} error {100 * s['max_error_rel_fs']:.2f} % FS"
              f"  hysteresis {100 * s['hysteresis_rel_fs']:.2f}"
              f" vs {100 * s['true_hysteresis_rel_fs']:.2f}"
              f" % FS ({100 * s['hysteresis_error_rel']:+.0f} %)")
    print(f"{len(seeds)} seeds in {time.perf_counter() - start:.1f} s: max error "
          f"{100 * worst_error:.2f} % FS, worst hysteresis error {100 * worst_h:.0f} %")


if __name__ == "__main__":
    main()
