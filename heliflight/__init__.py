"""heliflight: offboard flight control for small traditional helicopters.

Frames (the one convention used everywhere, see ``heliflight.frames``):
inertial NED (x north, y east, z down, as MAVLink LOCAL_POSITION_NED), body FRD,
ZYX Euler angles (roll, pitch, yaw), rotation matrices body -> NED. Seed 000's
model (Wang et al. 2019, eq. 7) already uses this frame (gravity is +g e3).
"""

__version__ = "0.1.0"
