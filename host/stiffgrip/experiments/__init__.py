"""The paper's experiments, reproduced and extended: each writes `<name>.json` and PNG plots.

Every experiment module exposes `register(subparsers)` (adding its `stiffgrip experiment <name>`
parser) and a `run_<name>(...)` function returning the result dict, so notebooks can call it.
"""
