"""The grasp session: device interfaces, the simulated rig, the state machine and its output."""
