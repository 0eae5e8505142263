"""Load rigs for a person: prompt and wait for Enter, or announce and wait a fixed time."""

from __future__ import annotations

import time
from collections.abc import Callable

from .errors import NoOperator
from .loads import KnownLoad


def instruction(load: KnownLoad | None, stage: str) -> str:
    if load is None:
        return "Remove every load from the sensor"
    verb = "Load the sensor with" if stage == "condition" else "Place"
    return f"{verb} {load.text} centred on the sensor's active area"


class PromptRig:
    """Asks the technician (input()) to place each load and press Enter."""

    def __init__(self, ask: Callable[[str], str] = input) -> None:
        self.ask = ask

    def apply(self, load: KnownLoad | None, stage: str) -> None:
        if stage == "done":
            print("Done: remove every load.")
            return
        prompt = f"{instruction(load, stage)}, then press Enter: "
        try:
            self.ask(prompt)
        except EOFError:
            raise NoOperator(f"the input closed at \"{prompt.strip()}\"; a guided run needs "
                             "someone at the keyboard (or use --non-interactive with "
                             "--points FILE)") from None


class AnnouncingRig:
    """Prints each instruction and allows `place_s` seconds (a loader, or a lab script)."""

    def __init__(self, place_s: float = 5.0, sleep: Callable[[float], object] = time.sleep) -> None:
        self.place_s = place_s
        self.sleep = sleep

    def apply(self, load: KnownLoad | None, stage: str) -> None:
        print(f"{instruction(load, stage)} (within {self.place_s:g} s)", flush=True)
        if stage != "done":
            self.sleep(self.place_s)
