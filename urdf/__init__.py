"""Data package: the paper arm's URDF (Fig. 2), shipped inside the wheel as ``lfdpso_pin.urdf``."""
