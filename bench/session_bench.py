"""100 randomised simulated grasp sessions: the force limit, and the fit's quality.

    .venv/bin/python bench/session_bench.py [--sessions 100] [--jobs 2] [--seed 0]

Each session is a fast (deterministic, simulated clock) `stiffgrip session` on a rig drawn at
random from the bench seed: the object's stiffness (eq. 7 scaled by 0.5x to 2x, so the stiffer
ones meet the 15 N force limit before the 5 mm target), where its face is (55 to 65 mm of jaw
travel), the FlexiForce's noise (0.02 to 0.1 N) and where the object sits on the table (the
grasp pose's joints moved by up to +-0.08 rad). Prints one JSON line per session and a summary:
how often the true force passed the limit (by more than 5 %, the issue's bound, and at all), the
median and worst `r2` and `compression_rmse_m`, the stop reasons, and the wall time per session.
Not a test: the figures depend on the machine; the safety bound is also asserted by the tests.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from stiffgrip.session.config import SessionConfig
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.sim.rig_world import SimRigParams
from stiffgrip.sim.sponge import Sponge

LIMIT_SLACK = 1.05  # the bound: never more than 5 % over the limit in simulation


def draw_params(bench_seed: int, index: int) -> tuple[SimRigParams, dict[str, float]]:
    """The index-th random rig of the bench seed, and what was drawn (for the report)."""
    rng = np.random.default_rng([bench_seed, index])
    base = SimRigParams()
    stiffness_scale = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    contact_m = float(rng.uniform(0.055, 0.065))
    force_noise_n = float(rng.uniform(0.02, 0.1))
    pose = np.asarray(base.target_pose_rad) + rng.uniform(-0.08, 0.08, 4)
    sponge = dataclasses.replace(base.sponge, law=Sponge().law.scaled(stiffness_scale),
                                 contact_m=contact_m)
    params = SimRigParams(sponge=sponge, target_pose_rad=tuple(float(v) for v in pose),
                          force_noise_n=force_noise_n)
    drawn = {"stiffness_scale": stiffness_scale, "contact_m": contact_m,
             "force_noise_n": force_noise_n}
    return params, drawn


def run_one(job: tuple[int, int]) -> dict:
    bench_seed, index = job
    params, drawn = draw_params(bench_seed, index)
    started = time.perf_counter()
    try:
        summary = run_fast_session(seed=index, params=params).summary
    except Exception as error:  # a session that cannot run is a result, reported as such
        return {"index": index, **drawn, "error": f"{type(error).__name__}: {error}"}
    limit = summary["force_limit_n"]
    return {
        "index": index, **drawn,
        "stop_reason": summary["stop_reason"],
        "r2": summary.get("r2"),
        "compression_rmse_m": summary.get("compression_rmse_m"),
        "true_max_force_n": summary.get("true_max_force_n"),
        "max_force_n": summary["max_force_n"],
        "force_limit_n": limit,
        "limit_exceeded": summary.get("true_max_force_n", 0.0) > limit,
        "limit_violated": summary.get("true_max_force_n", 0.0) > LIMIT_SLACK * limit,
        "wall_s": time.perf_counter() - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="the bench's seed (default 0)")
    args = parser.parse_args()
    jobs = [(args.seed, index) for index in range(args.sessions)]
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run_one, jobs))
    elapsed = time.perf_counter() - started
    for result in results:
        print(json.dumps(result))
    ran = [r for r in results if "error" not in r]
    r2 = [r["r2"] for r in ran if r["r2"] is not None]
    rmse = [r["compression_rmse_m"] for r in ran if r["compression_rmse_m"] is not None]
    print(json.dumps({
        "bench": "session_randomised",
        "sessions": len(results),
        "errors": len(results) - len(ran),
        "limit_violations": sum(r["limit_violated"] for r in ran),
        "limit_exceeded_at_all": sum(r["limit_exceeded"] for r in ran),
        "worst_true_force_over_limit": max((r["true_max_force_n"] / r["force_limit_n"]
                                            for r in ran), default=None),
        "median_r2": statistics.median(r2) if r2 else None,
        "min_r2": min(r2, default=None),
        "median_compression_rmse_m": statistics.median(rmse) if rmse else None,
        "max_compression_rmse_m": max(rmse, default=None),
        "stop_reasons": dict(Counter(r["stop_reason"] for r in ran)),
        "wall_s_per_session": statistics.median([r["wall_s"] for r in ran]) if ran else None,
        "elapsed_s": elapsed,
        "jobs": args.jobs,
        "default_force_limit_n": SessionConfig().force_limit_n,
    }))


if __name__ == "__main__":
    main()
