"""Ground contact, rotor run-up and the IMU's specific force of a plant: shared by the built-in SITL
(``sitl.engine``) and the physics backend of the real firmware (``sitl.ardupilot_json``). PURE.
"""
from __future__ import annotations

import numpy as np

from heliflight.frames import rotation_body_to_ned


def ground_contact(plant, x, yaw_rad: float | None = None):
    """The ground at z = 0 (NED): below or on it and not climbing, the vehicle rests level on it
    (velocities and rates zero, heading ``yaw_rad``: the skids' friction holds the heading of the
    step before; None keeps the stepped one); climbing through the contact lifts it off."""
    r = [float(v) for v in plant.rigid_state(x)]
    if r[2] < 0.0 or (r[2] == 0.0 and r[5] < 0.0):
        return x
    if r[5] < 0.0 and r[2] < 0.01:  # lifting off through the contact
        return x
    yaw = r[8] if yaw_rad is None else yaw_rad
    return plant.initial_state([r[0], r[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0, 0.0, 0.0])


def rotor_effect(u_rad, lift_scale: float, dcol_min_rad: float) -> list[float]:
    """Rotor below flight speed: thrust and control power scale with speed squared (``lift_scale``),
    so the inputs fade towards minimum collective and zero cyclic/tail (a stand-in for rotor physics)."""
    k = lift_scale
    if k >= 1.0:
        return list(u_rad)
    return [dcol_min_rad + k * (u_rad[0] - dcol_min_rad), k * u_rad[1], k * u_rad[2], k * u_rad[3]]


def specific_force_frd(plant, t_s: float, x, u_rad, g_m_s2: float) -> list[float]:
    """What an accelerometer reads (m/s^2, body FRD): (a - g e3) rotated into the body; resting on
    the ground a = 0, so it reads -g along the body's down axis."""
    r = [float(v) for v in plant.rigid_state(x)]
    if r[2] >= 0.0 and r[5] == 0.0:
        a_ned = [0.0, 0.0, 0.0]
    else:
        xd = plant(t_s, x, u_rad)
        a_ned = [float(xd[3]), float(xd[4]), float(xd[5])]
    f = np.array([a_ned[0], a_ned[1], a_ned[2] - g_m_s2])
    return (rotation_body_to_ned(*r[6:9]).T @ f).tolist()
