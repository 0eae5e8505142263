"""stiffgrip: on-line stiffness estimation for a low-cost, vision-guided robot gripper."""

__version__ = "0.1.0"
