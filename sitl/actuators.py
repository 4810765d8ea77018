"""Servo dynamics between the autopilot's servo outputs and the swashplate (ArduPilot
SIM_Helicopter consumes servo outputs through a delay buffer; here: delay, lag, rate limit).

Per servo, on the normalised servo position n in [-1, 1]:
    transport delay (whole steps) -> first-order lag (tau) -> slew-rate limit (norm/s).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class ServoParams:
    delay_s: float = 0.005  # command transport (PWM frame + servo electronics)
    lag_s: float = 0.015  # first-order time constant of a digital helicopter servo
    rate_norm_s: float = 10.0  # full travel -1..1 in 0.2 s (~0.1 s / 60 deg class servo)

    @classmethod
    def from_sitl(cls, s) -> "ServoParams":
        d = cls()
        return cls(
            delay_s=float(s.get("servo_delay_s", d.delay_s)),
            lag_s=float(s.get("servo_lag_s", d.lag_s)),
            rate_norm_s=float(s.get("servo_rate_norm_s", d.rate_norm_s)),
        )


class ServoBank:
    """N servos stepped at a fixed ``dt_s``; ``step(cmd) -> position`` (both normalised)."""

    def __init__(self, params: ServoParams, dt_s: float, initial):
        if dt_s <= 0 or params.lag_s < 0 or params.delay_s < 0 or params.rate_norm_s <= 0:
            raise ValueError("servo model: dt_s > 0, lag_s >= 0, delay_s >= 0, rate_norm_s > 0")
        self.params = params
        self.dt_s = dt_s
        n_delay = int(round(params.delay_s / dt_s))
        self._queue: deque = deque([list(initial)] * n_delay)
        self._pos = [float(v) for v in initial]
        self._alpha = 1.0 if params.lag_s == 0 else 1.0 - math.exp(-dt_s / params.lag_s)
        self._max_step = params.rate_norm_s * dt_s

    @property
    def position(self) -> list[float]:
        return list(self._pos)

    def reset(self, position) -> None:
        self._queue = deque([list(position)] * len(self._queue))
        self._pos = [float(v) for v in position]

    def step(self, command) -> list[float]:
        self._queue.append([float(v) for v in command])
        cmd = self._queue.popleft()
        out = []
        for pos, c in zip(self._pos, cmd):
            d = self._alpha * (c - pos)
            d = min(max(d, -self._max_step), self._max_step)
            out.append(min(max(pos + d, -1.0), 1.0))
        self._pos = out
        return list(out)
