"""Calibration procedures as Python APIs (the `stiffgrip calibrate` CLIs are thin layers):
the FlexiForce force sensor (force.py and the modules it uses) and the gripper (gripper*.py)."""
