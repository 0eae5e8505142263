"""What the bring-up commands (`setup arm`, `calibrate extrinsics`, `calibrate gripper --rig`)
share: the rig config read in bring-up mode, a check that an edit of it still loads, and the
servo chain opened with one-line errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from ..devices.dynamixel import BusConfig, DynamixelError, ServoChain
from ..session.rigs.rig_config import (
    RigConfig,
    RigConfigError,
    load_rig_config,
    rig_config_from_dict,
)
from .errors import CliError


def load_bringup_rig(path: Path) -> RigConfig:
    """The rig config at path in bring-up mode (a stereo pair may lack its files yet)."""
    try:
        return load_rig_config(path, require_calibration=False)
    except RigConfigError as error:
        raise CliError(str(error)) from None


def rig_check(path: Path) -> Callable[[dict[str, Any]], object]:
    """validate(document) for an edit of the rig config at path: it must still load in
    bring-up mode (RigConfigError says why not)."""
    return lambda document: rig_config_from_dict(document, path, require_calibration=False)


@contextmanager
def opened_chain(bus: BusConfig, names: tuple[str, ...] | None = None, *,
                 configure: bool = True) -> Iterator[ServoChain]:
    """The chain of `bus` (only the servos `names`, if given), opened and, with configure,
    pinged and configured; closed after. Every driver error becomes a CliError."""
    if names is not None:
        bus = dataclasses.replace(bus, servos=tuple(bus.servo(name) for name in names))
    try:
        chain = ServoChain.open(bus)
    except DynamixelError as error:
        raise CliError(f"the Dynamixel bus: {error} (`stiffgrip doctor`)") from None
    try:
        if configure:
            chain.configure()
        yield chain
    except DynamixelError as error:
        raise CliError(f"the Dynamixel bus on {bus.port}: {error}") from None
    finally:
        with suppress(Exception):  # closing is best effort after a failure
            chain.close()
