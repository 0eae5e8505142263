"""The health and the counters every rig reports the same way: its servos and its cameras."""

from __future__ import annotations

from typing import Any

from ...devices.dynamixel import ServoChain
from ..interfaces import DeviceHealth, ForceSensor, SessionCamera
from .locate import StereoLocator


def chain_health(chain: ServoChain) -> list[DeviceHealth]:
    """One PING per configured servo."""
    report = []
    for servo in chain.config.servos:
        try:
            chain.bus.ping(servo.id)
        except Exception as error:  # any failure means the same here: it does not answer
            report.append(DeviceHealth(servo.name, False, f"ID {servo.id} does not answer "
                                       f"({error})"))
        else:
            report.append(DeviceHealth(servo.name, True, f"{servo.model} ID {servo.id}"))
    return report


def chain_stats(chain: ServoChain) -> dict[str, Any]:
    """The bus's and the chain's counters, JSON-ready."""
    bus, counters = chain.bus.stats, chain.stats
    return {"bus": {"transactions": bus.transactions, "retries": bus.retries,
                    "timeouts": bus.timeouts, "corrupt_replies": bus.corrupt_replies,
                    "failures": bus.failures, "sync_writes": bus.sync_writes},
            "chain": {"power_losses": counters.power_losses, "restores": counters.restores,
                      "status_errors": counters.status_errors, "cycles": counters.cycles}}


def vision_health(camera: SessionCamera | None,
                  locator: StereoLocator | None) -> list[DeviceHealth]:
    """The front camera's report (or that it is not fitted), then the stereo pair's."""
    report = [camera.health() if camera is not None else
              DeviceHealth("front camera", True, "not fitted: the EKF runs on the encoder "
                           "alone")]
    if locator is not None:
        report.extend(locator.health())
    return report


class ChainRigReports:
    """`Rig.health` and `Rig.servo_stats` for a rig whose servos are a `ServoChain` (every
    rig here): the force sensor, each servo, the cameras. (`chain_controls.ChainRigControls`
    is the other half: holding the arm, its speed, the safe stop.)"""

    force: ForceSensor
    chain: ServoChain
    camera: SessionCamera | None
    locator: StereoLocator | None

    def health(self) -> list[DeviceHealth]:
        return [self.force.health(), *chain_health(self.chain),
                *vision_health(self.camera, self.locator)]

    def servo_stats(self) -> dict[str, Any]:
        return chain_stats(self.chain)
