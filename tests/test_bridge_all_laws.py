"""Every registered law flies the paper's climbing figure eight through the bridge against the SITL.

Lockstep over TCP on the X-Cell profile (hardware_profiles/xcell60_wang2019.yaml, envelope
max_tilt 0.6 rad, max_rate 3 rad/s), scenario wang2019 (the paper's disturbances from ~19 s and
+-10 % model error), SITL servo model on (5 ms delay, 15 ms lag, slew limit).

Actuator output (the full law), 40 s. Measured max per-axis RMS error (x, y, z) / RMS yaw error:
bbs-gpio 0.047 m / 0.030 rad, bbs-do 0.046 / 0.036, aflc 0.081 / 0.070, aadrc 0.054 / 0.021,
zouhuo 0.089 / 0.039, ppc 0.038 / 0.040; max tilt 0.35-0.45 rad. Bounds carry ~50 % margin.
Rates output (the law's rate setpoints through the autopilot's rate loop, our collective), 15 s
(climb, the reference's velocity jump at 7 s, most of the first lap; keeps the file under 90 s):
every law flies it. bbs-gpio 0.077 / 0.035, bbs-do 0.075 / 0.029, aflc 0.066 / 0.030, aadrc
0.088 / 0.033, zouhuo 0.123 / 0.050, ppc 0.061 / 0.056; max tilt 0.32-0.48 rad. aflc/aadrc fly it
with the rate-trajectory setpoint of heliflight/control/aflc.py and the X-Cell's retuned
translation poles (hardware_profiles/xcell60_wang2019.yaml).

Reproduce one flight: fly_against_sitl(load_profile("xcell60_wang2019"), output=..., lockstep=True,
duration_s=40.0, controller=law, scenario="wang2019") and flight_metrics(res, law, "wang2019", wall).
"""
from __future__ import annotations

import pytest

from heliflight.commands.demo import flight_metrics, fly_against_sitl
from heliflight.control.registry import FACTORIES
from heliflight.profile import load_profile

# law: (max per-axis RMS position error [m], RMS yaw error [rad]) bounds
ACTUATORS = {
    "bbs-gpio": (0.07, 0.05),
    "bbs-do": (0.07, 0.055),
    "aflc": (0.12, 0.10),
    "aadrc": (0.08, 0.035),
    "zouhuo": (0.13, 0.06),
    "ppc": (0.06, 0.06),
}
RATES_DURATION_S = 15.0  # climb + the velocity jump at 7 s + most of the first lap
RATES = {
    "bbs-gpio": (0.115, 0.055),
    "bbs-do": (0.11, 0.045),
    "aflc": (0.10, 0.045),
    "aadrc": (0.13, 0.05),
    "zouhuo": (0.18, 0.075),
    "ppc": (0.09, 0.085),
}


def test_every_registered_law_is_covered():
    # rateloop wraps one of these with an identified autopilot rate loop (controllers.rateloop of an
    # identified profile): tests/test_identify.py and tests/test_firmware_identify.py fly it
    assert set(ACTUATORS) == set(FACTORIES) - {"rateloop"} == set(RATES)


def _fly(law: str, output: str, duration_s: float) -> dict:
    res, wall = fly_against_sitl(load_profile("xcell60_wang2019"), output=output, lockstep=True,
                                 duration_s=duration_s, controller=law, scenario="wang2019", log=lambda s: None)
    m = flight_metrics(res, law, "wang2019", wall)
    assert res.failsafe is None, res.failsafe
    assert res.completed and res.t_s[-1] >= duration_s - 0.05
    assert res.fallback_confirmed  # control handed back to the autopilot at the end
    return m


@pytest.mark.parametrize("law", sorted(ACTUATORS))
def test_law_flies_the_figure_eight_in_actuator_output(law):
    m = _fly(law, "actuators", 40.0)
    pos_bound, yaw_bound = ACTUATORS[law]
    assert max(m["rms_error_m"].values()) < pos_bound
    assert m["rms_error_yaw_rad"] < yaw_bound


@pytest.mark.parametrize("law", sorted(RATES))
def test_law_flies_the_figure_eight_in_rates_output(law):
    m = _fly(law, "rates", RATES_DURATION_S)
    pos_bound, yaw_bound = RATES[law]
    assert max(m["rms_error_m"].values()) < pos_bound
    assert m["rms_error_yaw_rad"] < yaw_bound
