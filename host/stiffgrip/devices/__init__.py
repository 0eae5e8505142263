"""Device drivers: the Dynamixel bus, arm and gripper (the force board is in stiffgrip.link)."""
