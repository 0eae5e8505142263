"""`--object NAME|FILE` (`session`, `emulate rig`): which catalogue object a simulated rig
squeezes (`sim.object_catalogue`; host/docs/objects.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..sim.object_catalogue import ObjectCatalogueError, load_catalogue, load_object_choice
from ..sim.object_truth import ObjectTruth
from .errors import CliError


def add_object_argument(parser: argparse.ArgumentParser) -> None:
    names = ", ".join(load_catalogue())
    parser.add_argument("--object", metavar="NAME|FILE", default=None,
                        help=f"simulated rigs: the object between the jaws, one of {names} "
                             "(default sponge: the paper's eq. 7) or an object file "
                             "(host/docs/objects.md)")


def object_choice(text: str | None) -> ObjectTruth | None:
    """The nominal object --object names (None without it); CliError, one line, naming the
    catalogue's objects, for a bad name or file."""
    if text is None:
        return None
    try:
        spec = load_object_choice(text)
    except ObjectCatalogueError as error:
        message = str(error)
        names = ", ".join(load_catalogue())
        if names not in message:
            message += f" (or give one of the catalogue's objects: {names})"
        raise CliError(f"--object {text}: {message}") from None
    return ObjectTruth(spec)


def object_argument_for_child(text: str) -> str:
    """The --object value for a child process (which may run elsewhere): a file's absolute
    path, a catalogue name as it is."""
    return text if text in load_catalogue() else str(Path(text).resolve())
