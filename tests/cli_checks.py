"""What the tests ask of a command given bad input: one line on stderr, no traceback."""

from __future__ import annotations

from stiffgrip.cli.main import main


def one_line_error(argv: list[str], capsys, status: int = 2) -> str:
    """Run `stiffgrip argv` in-process; assert it exited with status and printed one line
    starting "stiffgrip", and no traceback; return that line."""
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse's usage errors
        code = exited.code
    err = capsys.readouterr().err
    assert code == status and "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stiffgrip"), err
    return lines[0]
