"""A field session's defaults: how long it records and the lean protocol (docs/field.md)."""

#: The lean protocol a field session follows by default: the torso bows forward 0..45 deg
#: and leans +-10 deg sideways at the hips while the neck sweeps (SimulationSettings.
#: lean_sweep_deg): a yaw offset about the torso's z is then told from the placement's yaw.
FIELD_LEAN_DEG = (45.0, 10.0)
#: Frames of a field session by default (``ipmcal simulate --target field``): 90 s at
#: 10 Hz, five bows (docs/field.md: 600 frames left neck_yaw 0.052 deg off on one session).
FIELD_FRAMES = 900
