"""The rigs a session runs on, each filling `session.interfaces.Rig`: the fast in-process rig on a
simulated clock (`sim_rig`), and the rig of a rig config (`hardware_rig`: the hardware, or the
simulated rig's process that `rig_process` starts), with the device adapters they share (the
cameras, the stereo locator, the force sensor over the link, health)."""
