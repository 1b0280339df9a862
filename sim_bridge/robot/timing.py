"""Simulation timing both worlds share: physics at 240 Hz, control at 30 Hz."""

PHYSICS_HZ = 240
CONTROL_HZ = 30
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ  # 8 physics steps per control step
CONTROL_DT_S = 1.0 / CONTROL_HZ
PHYSICS_DT_S = 1.0 / PHYSICS_HZ
