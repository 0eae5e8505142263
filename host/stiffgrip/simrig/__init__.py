"""The simulated rig as a process of its own (`stiffgrip emulate rig`): the world, its
devices behind ptys, its cameras as loopback MJPEG streams, the rig config that names them,
and the side channel (truth, faults) that a hardware rig does not have."""
