"""What a rig whose servos are one `ServoChain` does to keep the arm safe: `Rig.hold_still`,
`Rig.set_arm_speed` and `Rig.safe_stop` (every rig here: the fast simulated one and the serial
one, hardware or the simulated rig's process).

The arm never goes limp on purpose: after a fault its joints hold where they are, and only
the gripper lets go. (A torque-off arm falls onto whatever is below it.)
"""

from __future__ import annotations

from ...devices.dynamixel import Gripper, ServoChain
from ...devices.dynamixel.arm import DynamixelArm

MOVING_SPEED = "moving_speed"
MOVING_SPEED_MAX = 1023  # the register's top value; 0 there means "as fast as it goes"


class ChainRigControls:
    """The servo-safety half of `session.interfaces.Rig` on a `ServoChain`."""

    chain: ServoChain
    arm: DynamixelArm
    gripper: Gripper

    def hold_still(self) -> None:
        """Every servo holds where it is: its goal set to its present position, torque on
        (servos a power loss or a stop left limp are torqued on again without moving).
        Raises the bus's error when a servo does not answer."""
        self.chain.enable_torque()

    def set_arm_speed(self, speed_rad_s: float | None) -> None:
        """Cap every arm joint's moving speed at speed_rad_s (rad/s; a joint configured slower
        keeps its own); None: back to the configured speeds."""
        for name in self.arm.joint_names:
            servo = self.chain.servos[name]
            configured = servo.moving_speed_rad_s  # 0: the servo's top speed
            if speed_rad_s is None:
                speed = configured
            else:
                speed = speed_rad_s if configured == 0 else min(speed_rad_s, configured)
            units = round(speed / servo.spec.speed_unit_rad_s)
            # A cap must never round to 0, which the servo takes as its top speed.
            value = 0 if speed == 0 else min(max(units, 1), MOVING_SPEED_MAX)
            item = servo.spec.item(MOVING_SPEED)
            self.chain.bus.write(servo.id, item.address, item.length, value)

    def safe_stop(self) -> str:
        """After a fault, at once and best effort: the arm's joints hold where they are
        (torque on at the present position, again if a power loss left them limp) and the
        gripper is told to open (torque on where it is first; if it cannot be told, its
        torque goes off). Returns what was done, in words."""
        done = []
        try:
            self.chain.enable_torque(list(self.arm.joint_names))
            done.append("the arm holds where it is")
        except Exception as error:  # any failure means the same here: it does not answer
            done.append(f"the arm does not answer ({type(error).__name__})")
        try:
            self.chain.enable_torque([self.gripper.name])
            self.gripper.open()
            done.append("the gripper was told to open")
        except Exception:
            try:
                self.chain.disable_torque([self.gripper.name])
                done.append("the gripper could not be told to open: its torque is off")
            except Exception as error:
                done.append(f"the gripper does not answer ({type(error).__name__})")
        return "; ".join(done)
