"""The simulated vehicle, without I/O: plant + servos + sensors + autopilot, one fixed step at a time.

Per step (``dt_s``, default 2.5 ms = ArduCopter's 400 Hz main loop):
    estimate (sensors) -> autopilot -> mixing (heliflight.mixing, PWM for SERVO_OUTPUT_RAW)
    -> servo dynamics -> swashplate (inverse mixing) -> plant RK4 step (+ wind, paper disturbances)
    -> ground contact.
The plant is any model registered in ``sitl.plants`` (u = [col, lon, lat, ped] rad from trim).
Time is an integer microsecond counter, so time stamps are exact in lockstep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from heliflight.control.allocation import LinearAllocation
from heliflight.mixing import ActuatorMap
from heliflight.scenarios import make_scenario
from sitl.actuators import ServoBank, ServoParams
from sitl.apcontrol import ApController, ApGains
from sitl.ardupilot import HFA_SCRIPT
from sitl.autopilot import PX4_MODES, ARDUPILOT_MODES, Autopilot
from sitl.contact import ground_contact, rotor_effect, specific_force_frd
from sitl.ftp import FileStore
from sitl.integrate import rk4_step
from sitl.plants import make_plant
from sitl.sensors import NoiseParams, SensorModel
from sitl.wind import Wind, WindParams

DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # lat deg, lon deg, alt m AMSL (PX4 SITL default)
EARTH_RADIUS_M = 6378137.0
STARTS = ("ground", "air")
SITL_KEYS = {
    "servo_delay_s", "servo_lag_s", "servo_rate_norm_s", "gyro_noise_rad_s", "att_noise_rad", "pos_noise_m",
    "pos_noise_gnss_m", "pos_noise_tau_s", "vel_noise_m_s", "vel_noise_gnss_m_s", "accel_noise_m_s2", "latency_s",
    "wind_n_m_s", "wind_e_m_s", "gust_std_m_s", "gust_tau_s", "drag_area_m2",
} | {f.name for f in fields(ApGains)}


def check_sitl_section(profile) -> None:
    """Unknown keys under ``sitl:`` are typos: refuse them with file and key."""
    from heliflight.profile import ProfileError

    for key in profile.sitl:
        if key not in SITL_KEYS:
            raise ProfileError(f"{profile.source_path}: unknown key 'sitl.{key}'; allowed here: {sorted(SITL_KEYS)}")
    if profile.actuators is None:
        raise ProfileError(f"{profile.source_path}: the SITL needs an 'actuators' section (swashplate, servos)")


@dataclass(frozen=True)
class EngineConfig:
    flavour: str = "ardupilot"
    scenario: str = "hover"
    noise: str = "default"
    latency_s: float | None = None
    seed: int = 0
    home: tuple[float, float, float] = DEFAULT_HOME
    dt_s: float = 0.0025
    start: str = "ground"  # "air": armed, holding the scenario's initial state
    wind_ned_m_s: tuple[float, float, float] | None = None
    gust_std_m_s: float | None = None
    ekf_warmup_s: float = 2.0  # ArduPilot flavour: boot to position estimate (firmware ~42 s)
    factory_params: bool = False  # ArduPilot: firmware defaults, no script (else set up for heliflight)
    fs_dir: str | None = None  # the vehicle's files (FTP, scripts/); None: in memory
    rate_loop: str = "firmware"  # ArduPilot GUIDED body rates: the firmware's response, or "fast" (ours)

# what `heliflight setup` installs; the SITL only checks that the file exists (it emulates the script)
SCRIPT_STAND_IN = b"-- heliflight_act.lua: SITL stand-in, the SITL emulates the script's behaviour\n"


class Engine:
    def __init__(self, profile, cfg: EngineConfig):
        if cfg.start not in STARTS:
            raise ValueError(f"start must be one of {list(STARTS)}, got {cfg.start!r}")
        check_sitl_section(profile)
        self.profile = profile
        self.cfg = cfg
        s = profile.sitl
        self.dt_s = cfg.dt_s
        self.dt_us = int(round(cfg.dt_s * 1e6))
        rng = np.random.default_rng(cfg.seed)
        self.rng_sensors, self.rng_wind, rng_plant = rng.spawn(3)
        self.scenario = make_scenario(cfg.scenario)
        wp = WindParams.from_sitl(s)
        if cfg.wind_ned_m_s is not None or cfg.gust_std_m_s is not None:
            wp = WindParams(
                mean_ned_m_s=tuple(cfg.wind_ned_m_s) if cfg.wind_ned_m_s is not None else wp.mean_ned_m_s,
                gust_std_m_s=cfg.gust_std_m_s if cfg.gust_std_m_s is not None else wp.gust_std_m_s,
                gust_tau_s=wp.gust_tau_s, drag_area_m2=wp.drag_area_m2)
        self.wind = Wind(wp, cfg.dt_s, self.rng_wind)
        # the scenario's disturbance goes to the plant as it is (the VARIO's gust acts through its
        # induced velocity, seed 002 eq. 7); the wind's drag is the plant's external force
        self.plant = make_plant(profile, rng_plant, self.scenario.perturb_fraction, self.scenario.disturbance)
        self.amap = ActuatorMap.from_profile(profile)
        alloc = LinearAllocation.from_profile(profile)
        self.gains = ApGains.from_sitl(s, profile.envelope)
        latency = float(s.get("latency_s", 0.03)) if cfg.latency_s is None else cfg.latency_s
        self.sensors = SensorModel(NoiseParams.from_sitl(s, cfg.noise), latency, cfg.dt_s, self.rng_sensors)
        if not cfg.ekf_warmup_s >= 0 or not math.isfinite(cfg.ekf_warmup_s):
            raise ValueError(f"ekf_warmup_s must be a finite number >= 0, got {cfg.ekf_warmup_s}")
        self.autopilot = Autopilot(cfg.flavour, ApController(alloc, self.gains, cfg.dt_s), self.amap, cfg.dt_s,
                                   home_alt_m=cfg.home[2], factory_params=cfg.factory_params,
                                   ekf_warmup_s=cfg.ekf_warmup_s, rate_loop=cfg.rate_loop)
        self.files = FileStore(cfg.fs_dir)
        if cfg.flavour == "ardupilot" and not cfg.factory_params:
            if not self.files.is_dir("scripts"):
                self.files.mkdir("scripts")
            if not self.files.exists(HFA_SCRIPT):
                self.files.write(HFA_SCRIPT, SCRIPT_STAND_IN)
        self.autopilot.boot(0, self.files.exists(HFA_SCRIPT))
        x0 = list(self.scenario.x0)
        if cfg.start == "ground":
            x0 = [x0[0], x0[1], 0.0, 0, 0, 0, 0, 0, x0[8], 0, 0, 0]
        self.x = self.plant.initial_state(x0)
        self.t_us = 0
        u0 = [0.0, 0.0, 0.0, 0.0] if cfg.start == "air" else [self.amap.dcol_from_thrust01(0.0), 0, 0, 0]
        mix0 = self.amap.mix(u0)
        self.pwm_us = self._with_rsc(mix0.pwm_us)
        self.servos = ServoBank(ServoParams.from_sitl(s), cfg.dt_s, mix0.servo_norm)
        self.u_plant = list(self.amap.servo_norm_to_u(mix0.servo_norm))
        self._u_rotor = list(self.u_plant)
        self.accel_frd = [0.0, 0.0, -alloc.params.g_m_s2]
        self.est = self.sensors.sample(0, self.rigid(), self.accel_frd)
        if cfg.start == "air":
            ap = self.autopilot
            ap._est = self.est
            ap.mode = (ARDUPILOT_MODES["GUIDED"] if ap.ardupilot else PX4_MODES["AUTO.LOITER"])
            ap.armed = True
            ap.landed = False
            ap._capture_hold()
            ap.skip_warmup()

    # -- state ------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self.t_us * 1e-6

    def rigid(self) -> list[float]:
        return [float(v) for v in self.plant.rigid_state(self.x)]

    def true_disturbances(self) -> np.ndarray:
        return self.plant.true_disturbances(self.time_s, self.x, self.u_plant)

    def global_position(self, pos_ned_m) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a NED position from home (flat earth)."""
        lat0, lon0, alt0 = self.cfg.home
        lat = lat0 + math.degrees(pos_ned_m[0] / EARTH_RADIUS_M)
        lon = lon0 + math.degrees(pos_ned_m[1] / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon, alt0 - pos_ned_m[2]

    # -- one step ---------------------------------------------------------------------------

    def step(self) -> None:
        t_us = self.t_us
        self.est = self.sensors.sample(t_us, self.rigid(), self.accel_frd)
        u_cmd = self.autopilot.step(t_us, self.est)
        if not all(math.isfinite(v) for v in u_cmd):  # never let NaN reach a servo
            u_cmd = list(self.u_plant)
        mix = self.amap.mix(u_cmd)
        self.autopilot.ctl.feedback_saturation(mix.saturated)
        self.pwm_us, servo_target = self._with_rsc(mix.pwm_us), mix.servo_norm
        lua = self.autopilot.lua
        held = lua.active(t_us) if lua is not None else {}
        if held:  # heliflight_act.lua holds these outputs; the servos follow the PWM it set
            self.pwm_us = self.pwm_us | held
            if any(ch in held for ch in self.amap.channels):
                servo_target = self.amap.mix(self.amap.unmix_pwm(self.pwm_us)).servo_norm
        servo_pos = self.servos.step(servo_target)
        self.u_plant = self.amap.servo_norm_to_u(servo_pos).tolist()
        u_rotor = self._u_rotor = self._rotor_effect(self.u_plant)
        rigid = self.rigid()
        if self.wind.p.active:
            self.wind.step()
            self.plant.external_force_frd_n = tuple(self.wind.force_frd_n(rigid))
        t = t_us * 1e-6
        x = rk4_step(self.plant, t, self.x, u_rotor, self.dt_s)
        self.x = self._ground_contact(x)
        self.t_us = t_us + self.dt_us
        self._update_accel()

    def _with_rsc(self, pwm_us: dict) -> dict:
        """ArduPilot: SERVO8 is the HeliRSC output (throttle ramp), as SERVO_OUTPUT_RAW shows it."""
        ap = self.autopilot
        if not ap.ardupilot:
            return dict(pwm_us)
        return dict(pwm_us) | {8: ap.rotor.output_pwm_us(ap.armed, ap.params)}

    def _rotor_effect(self, u) -> list[float]:
        return rotor_effect(u, self.autopilot.lift_scale(), float(self.amap.dcol_from_thrust01(0.0)))

    def reboot(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the autopilot restarts, the vehicle stays where it is."""
        self.autopilot.boot(self.t_us, self.files.exists(HFA_SCRIPT))

    def _ground_contact(self, x):
        return ground_contact(self.plant, x)

    def _update_accel(self) -> None:
        """Specific force in body FRD from the plant derivative (for HIGHRES_IMU)."""
        self.accel_frd = specific_force_frd(self.plant, self.time_s, self.x, self._u_rotor, self.autopilot.ctl.gravity)
