"""Our plant of one airframe as the vehicle of the real firmware: servo PWM in, sensors out. PURE.

Per firmware frame (fixed ``dt_s``):
    servo PWM -> servo norms as the firmware writes them (``ActuatorMap.servo_norms_from_firmware_pwm``)
    -> servo dynamics (``sitl.actuators``, the profile's sitl section) -> blade pitch (the profile's
    swashplate inverse) -> rotor speed from the RSC channel -> plant RK4 step (+ wind, the
    scenario's disturbances) -> ground contact -> gyro, specific force, position, velocity, attitude.

Scenario ``none`` (default): the airframe as its profile says. A named scenario
(``heliflight.scenarios``) adds its parameter error and disturbances, on physics time from the
firmware's boot (its ground wait included: seed 000's disturbances from 20 s act from the ground).

Rotor: the firmware's RSC output (H_RSC_MODE 2, external governor) over H_RSC_SETPOINT is the
governor's target as a fraction of the nominal rotor speed; the rotor follows it with the time
constant ``ROTOR_SPOOL_TAU_S`` and thrust and control power scale with speed squared
(``sitl.contact.rotor_effect``). The plants are linearised at the nominal speed, so the target is
capped there. The VARIO plant's own rotor-speed state (seed 002) runs as the model has it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.bridge.ardupilot_parm import RSC_CHANNEL, RSC_SETPOINT_PCT
from heliflight.mixing import ActuatorMap
from heliflight.scenarios import make_scenario
from heliflight.sim import wind_for
from sitl.actuators import ServoBank, ServoParams
from sitl.ardupilot_json.protocol import SensorReply, ServoFrame
from sitl.contact import ground_contact, rotor_effect, specific_force_frd
from sitl.engine import check_sitl_section
from sitl.integrate import rk4_step
from sitl.plants import make_plant
from sitl.wind import Wind, WindParams

ROTOR_SPOOL_TAU_S = 1.0  # governed rotor speed following its set point (model assumption, stated)
RSC_PWM_MIN_US, RSC_PWM_MAX_US = 1000, 2000  # SERVO8_MIN/MAX of the generated parameter file


NO_SCENARIO = "none"  # the airframe as its profile says: no paper disturbance, no parameter error


@dataclass(frozen=True)
class VehicleConfig:
    scenario: str = NO_SCENARIO
    wind_m_s: float = 0.0
    wind_from_deg: float = 0.0
    gust_fraction: float = 0.2
    seed: int = 0
    dt_s: float = 0.0025


class JsonVehicle:
    def __init__(self, profile, cfg: VehicleConfig):
        check_sitl_section(profile)
        self.profile, self.cfg = profile, cfg
        self.dt_s = cfg.dt_s
        rng_wind, rng_plant = np.random.default_rng(cfg.seed).spawn(2)
        self.scenario = None if cfg.scenario == NO_SCENARIO else make_scenario(cfg.scenario)
        perturb = self.scenario.perturb_fraction if self.scenario else 0.0
        disturbance = self.scenario.disturbance if self.scenario else None
        self.yaw0_rad = float(self.scenario.x0[8]) if self.scenario else 0.0
        drag = wind_for(profile, cfg.wind_m_s).drag_area_m2  # the profile's, or the X-Cell's scaled by mass
        wp = WindParams.from_speed(cfg.wind_m_s, cfg.wind_from_deg, cfg.gust_fraction, drag_area_m2=drag)
        self.wind = Wind(wp, cfg.dt_s, rng_wind)
        self.plant = make_plant(profile, rng_plant, perturb, disturbance)
        self.amap = ActuatorMap.from_profile(profile)
        self.g_m_s2 = float(profile.physics["gravity_m_s2"])
        self._dcol_min_rad = float(self.amap.dcol_from_thrust01(0.0))
        self.reset()

    def reset(self) -> None:
        """At rest on the ground at home, rotor stopped, servos where a disarmed firmware puts them."""
        self.x = self.plant.initial_state([0.0, 0.0, 0.0, 0, 0, 0, 0, 0, self.yaw0_rad, 0, 0, 0])
        u0 = [self._dcol_min_rad, 0.0, 0.0, 0.0]
        self.servos = ServoBank(ServoParams.from_sitl(self.profile.sitl), self.dt_s, self.amap.mix(u0).servo_norm)
        self.rotor_speed = 0.0  # fraction of nominal
        self.u_rotor_rad = list(u0)
        self.t_s = 0.0
        self.accel_frd = specific_force_frd(self.plant, 0.0, self.x, self.u_rotor_rad, self.g_m_s2)

    def rigid(self) -> list[float]:
        return [float(v) for v in self.plant.rigid_state(self.x)]

    def rotor_target(self, frame: ServoFrame) -> float:
        """Governor target as a fraction of the nominal rotor speed, from the RSC channel."""
        throttle = (frame.channel(RSC_CHANNEL) - RSC_PWM_MIN_US) / (RSC_PWM_MAX_US - RSC_PWM_MIN_US)
        return min(max(throttle / (RSC_SETPOINT_PCT / 100.0), 0.0), 1.0)

    def step(self, frame: ServoFrame) -> SensorReply:
        pwm = {ch: frame.channel(ch) for ch in self.amap.channels}
        servo_pos = self.servos.step(self.amap.servo_norms_from_firmware_pwm(pwm))
        u_blade = self.amap.servo_norm_to_u(servo_pos).tolist()
        a = 1.0 - math.exp(-self.dt_s / ROTOR_SPOOL_TAU_S)
        self.rotor_speed += a * (self.rotor_target(frame) - self.rotor_speed)
        self.u_rotor_rad = rotor_effect(u_blade, self.rotor_speed ** 2, self._dcol_min_rad)
        if self.wind.p.active:
            self.wind.step()
            self.plant.external_force_frd_n = tuple(self.wind.force_frd_n(self.rigid()))
        x = rk4_step(self.plant, self.t_s, self.x, self.u_rotor_rad, self.dt_s)
        if not all(math.isfinite(float(v)) for v in x):
            raise FloatingPointError(f"plant state not finite at t = {self.t_s:.3f} s")
        self.x = ground_contact(self.plant, x, yaw_rad=float(self.plant.rigid_state(self.x)[8]))
        self.t_s += self.dt_s
        self.accel_frd = specific_force_frd(self.plant, self.t_s, self.x, self.u_rotor_rad, self.g_m_s2)
        return self.reply()

    def reply(self) -> SensorReply:
        r = self.rigid()
        return SensorReply(self.t_s, tuple(r[9:12]), tuple(self.accel_frd), tuple(r[0:3]), tuple(r[3:6]),
                           tuple(r[6:9]))
