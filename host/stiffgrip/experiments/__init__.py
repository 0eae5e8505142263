"""The paper's experiments, reproduced and extended: each writes `<name>.json` and PNG plots.

Every experiment module exposes a `run_<name>(...)` function that returns the result dict and,
given an out_dir, writes its files there, so notebooks can call it; `stiffgrip experiment
<name>` (stiffgrip.cli.experiment) is a thin layer over it.
"""
