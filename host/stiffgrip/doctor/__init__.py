"""`stiffgrip doctor`'s checks: is this machine ready for a hardware session?"""
