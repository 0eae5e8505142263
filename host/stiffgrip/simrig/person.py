"""`RigPerson`: the person at a simulated rig, for tests and scripts.

Bring-up asks a person to do things no driver can: rest a known weight on the FlexiForce,
put the red marker in the gripper, the block on the table, an object between the jaws, hold
a checkerboard up to the cameras. On `stiffgrip emulate rig` a script does them through the
rig's side channel (`POST /person/<action>`, `simrig.control.RigControl.act`; the actions and
their JSON in host/docs/rigs.md):

    person = RigPerson.of_rig_file("rig.toml")     # its [simulation] url
    person.place_load(2.0)                          # 2 N on the sensor, the jaws emptied
    person.place_object("rigid")                    # the metal block for calibrate gripper
    person.arm()["joint_angles_deg"]                # what bring-up must find

Each call returns what is placed afterwards (the truth document's "person" table), or
raises `RigPersonError` with the rig's reason.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

from ..toml_files import read_toml

REQUEST_TIMEOUT_S = 10.0  # a hang guard: the rig answers within milliseconds


class RigPersonError(RuntimeError):
    """The rig refused the request (the message says why) or did not answer."""


class RigPerson:
    """The person at the simulated rig whose side channel is at url (`[simulation] url`)."""

    def __init__(self, url: str, timeout_s: float = REQUEST_TIMEOUT_S) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = timeout_s

    @classmethod
    def of_rig_file(cls, path: str | Path) -> RigPerson:
        """The person at the rig a rig config's `[simulation] url` names."""
        path = Path(path)
        simulation = read_toml(path, RigPersonError, "the rig config").get("simulation")
        url = simulation.get("url") if isinstance(simulation, dict) else None
        if not isinstance(url, str):
            raise RigPersonError(f"{path}: no [simulation] url; give the rig config "
                                 "`stiffgrip emulate rig` printed")
        return cls(url)

    # ------------------------------------------------------------------ the actions
    def place_load(self, newtons: float) -> dict[str, Any]:
        """Rest a weight of `newtons` (N) on the FlexiForce (0 takes it off); the jaws are
        emptied first."""
        return self._act("place_load", {"newtons": newtons})

    def hand_marker(self, held: bool = True) -> dict[str, Any]:
        """Put the red marker in the gripper (the stereo pair sees it at the grasp point), or
        take it out."""
        return self._act("hand_marker", {"held": held})

    def place_block(self, present: bool = True) -> dict[str, Any]:
        """Put the red block on the table at the world's block centre, or take it away."""
        return self._act("place_block", {"present": present})

    def place_object(self, kind: str) -> dict[str, Any]:
        """Put "sponge", a "rigid" metal block or "none" between the jaws (it goes in the
        first time they are open wider than its face); a weight on the sensor comes off."""
        return self._act("place_object", {"kind": kind})

    def connect_servo(self, name: str, connected: bool = True) -> dict[str, Any]:
        """Plug the servo the rig calls `name` (base_yaw ... gripper) into the chain, or pull
        its cable out."""
        return self._act("connect_servo", {"name": name, "connected": connected})

    def show_board(self, camera: str, views: int, period_s: float = 1.0,
                   seed: int | None = None) -> dict[str, Any]:
        """Hold the checkerboard up to "stereo" (both cameras) or "front": `views` distinct
        poses, one every period_s (s), then away; views=0 takes it away now."""
        request: dict[str, Any] = {"camera": camera, "views": views, "period_s": period_s}
        if seed is not None:
            request["seed"] = seed
        return self._act("show_board", request)

    # ------------------------------------------------------------------ the truth
    def truth(self) -> dict[str, Any]:
        """The rig's whole truth document (`GET /truth`: every force sample of the last five
        minutes, so megabytes; `now` is small)."""
        return self._send(urllib.request.Request(f"{self.url}/truth"))

    def now(self) -> dict[str, Any]:
        """The truth now (`GET /truth/now`): "sample" (the last force sample's true t_s,
        compression_m, force_n, x_jaw_m), "arm" (as `arm`) and "person" (what is placed)."""
        return self._send(urllib.request.Request(f"{self.url}/truth/now"))

    def arm(self) -> dict[str, Any]:
        """The arm's true pose: servo_angles_deg, joint_angles_deg and servo_ids by servo
        name, grasp_point_mm; RigPersonError before the bus has published one."""
        arm = self.now()["arm"]
        if arm is None:
            raise RigPersonError(f"{self.url}: the rig's bus has not published a pose yet")
        return arm

    # ------------------------------------------------------------------ HTTP
    def _act(self, action: str, request: dict[str, Any]) -> dict[str, Any]:
        body = json.dumps(request).encode()
        reply = self._send(urllib.request.Request(
            f"{self.url}/person/{action}", data=body, method="POST",
            headers={"Content-Type": "application/json"}))
        return reply["person"]

    def _send(self, request: urllib.request.Request) -> dict[str, Any]:
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                return json.loads(response.read())
        except urllib.error.HTTPError as error:
            raise RigPersonError(_reason(error)) from None
        except (urllib.error.URLError, OSError) as error:
            raise RigPersonError(f"the simulated rig at {self.url} does not answer: "
                                 f"{error}") from None


def _reason(error: urllib.error.HTTPError) -> str:
    """The rig's own reason for a refusal (its JSON "error"), else the HTTP status."""
    try:
        return str(json.loads(error.read())["error"])
    except (ValueError, KeyError, TypeError, OSError):
        return f"HTTP {error.code} from {error.url}"
