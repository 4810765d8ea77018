"""``verify_actuator_path`` against a simulated autopilot output on a virtual clock: the delays it
measures, and the pilot-readable reasons it fails with. (The real firmware: test_firmware_actuators.py.)"""
from __future__ import annotations

from heliflight.bridge.actuator_check import ActuatorOps, verify_actuator_path


class FakeServos:
    """Servo outputs the way ArduPilot + heliflight_act.lua behave: a command shows after
    ``apply_delay_s``; ``timeout_s`` after the last command the mixer value (``mixer_us``) is back.
    SERVO_OUTPUT_RAW every ``period_s`` arrives ``latency_s`` later."""

    def __init__(self, apply_delay_s=0.004, timeout_s=0.1, period_s=0.005, latency_s=0.001, mixer_us=1500,
                 obeys=True, releases=True):
        self.t = 0.0
        self.apply_delay_s, self.timeout_s, self.period_s, self.latency_s = apply_delay_s, timeout_s, period_s, latency_s
        self.mixer_us, self.obeys, self.releases = mixer_us, obeys, releases
        self.cmds: list[tuple[float, dict]] = []
        self.latest = None
        self.next_sample = 0.0

    def output_at(self, t: float, ch: int) -> int:
        val = self.mixer_us
        for t_cmd, pwm in self.cmds:
            if ch in pwm and self.obeys and t_cmd + self.apply_delay_s <= t:
                if not self.releases or t < t_cmd + self.timeout_s:
                    val = pwm[ch]
        return val

    def send(self, pwm: dict) -> None:
        self.cmds.append((self.t, dict(pwm)))

    def pump(self, max_s: float) -> None:
        end = self.t + max(max_s, 1e-4)
        while self.next_sample + self.latency_s <= end:
            self.t = self.next_sample + self.latency_s
            self.latest = (self.t, tuple(self.output_at(self.next_sample, c) for c in range(1, 17)))
            self.next_sample += self.period_s
            return
        self.t = end

    def ops(self, ready=True) -> ActuatorOps:
        return ActuatorOps(self.send, lambda: self.latest, self.pump, lambda: self.t,
                           None if ready is None else (lambda: ready))


def test_measures_follow_and_release_delays():
    srv = FakeServos()
    r = verify_actuator_path(srv.ops(), channel=4, offset_us=30)
    assert r.ok, r.reason
    assert (r.base_pwm_us, r.commanded_pwm_us) == (1500, 1530)
    assert 0.004 <= r.follow_delay_s <= 0.004 + 0.005 + 0.001 + 1e-9  # apply delay + a sample period + latency
    assert 0.1 <= r.release_delay_s <= 0.1 + 0.006 + 1e-9
    assert r.samples_held >= 50  # 0.3 s at 200 Hz


def test_offset_goes_down_near_the_top_of_the_range():
    r = verify_actuator_path(FakeServos(mixer_us=2150).ops(), channel=1, offset_us=30)
    assert r.ok and r.commanded_pwm_us == 2120


def test_script_not_running_is_said_in_words():
    r = verify_actuator_path(FakeServos().ops(ready=False))
    assert not r.ok and r.reason.startswith("script not running: no 'heliflight_act: ready' since boot")


def test_no_follow_no_release_too_slow():
    r = verify_actuator_path(FakeServos(obeys=False).ops())
    assert not r.ok and r.reason.startswith("SERVO_OUTPUT_RAW did not follow: channel 4 stayed near 1500 us")
    r = verify_actuator_path(FakeServos(releases=False).ops())
    assert not r.ok and "did not take channel 4 back" in r.reason and r.follow_delay_s is not None
    r = verify_actuator_path(FakeServos(apply_delay_s=0.03).ops())
    assert not r.ok and r.reason.startswith("SERVO_OUTPUT_RAW followed too late")
    r = verify_actuator_path(FakeServos(timeout_s=0.3).ops(), timeout_ms=100, margin_s=0.05)
    assert not r.ok and "more than the timeout 100 ms" in r.reason


def test_no_servo_telemetry():
    srv = FakeServos()
    srv.next_sample = 1e9
    r = verify_actuator_path(srv.ops())
    assert not r.ok and r.reason.startswith("no SERVO_OUTPUT_RAW within 1.5 s")
