"""The bridge as the pilot's transmitter, for a bench or a SITL with no radio (``fly --virtual-rc``).

Sent as RC_CHANNELS_OVERRIDE from the pump at ``rate_hz`` (the firmware drops overrides after
RC_OVERRIDE_TIME, 3 s by default, so >= 2 Hz keeps them): roll, pitch and yaw sticks at their trim, the
collective stick centred (mid = hold height in LOITER / ALT_HOLD), the motor interlock low or high as
the start-up asks. Released (value 0 per channel) on exit. Only on an autopilot that says it is a
simulator (``ardupilot.simulator_evidence``) unless confirmed: on a real aircraft it would hide the
absence of a pilot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

INTERLOCK_OFF_US, INTERLOCK_ON_US = 1000, 2000


@dataclass
class VirtualRC:
    sticks_us: dict[int, int]  # channel -> PWM (roll, pitch, yaw at trim; collective centred)
    interlock_channel: int
    interlock_reversed: bool = False
    interlock_on: bool = False
    rate_hz: float = 5.0
    _last_s: float = field(default=-math.inf, repr=False)

    def interlock_us(self) -> int:
        on = self.interlock_on != self.interlock_reversed
        return INTERLOCK_ON_US if on else INTERLOCK_OFF_US

    def channels_us(self) -> dict[int, int]:
        return {**self.sticks_us, self.interlock_channel: self.interlock_us()}

    def set_interlock(self, on: bool) -> None:
        self.interlock_on = on
        self._last_s = -math.inf  # send the change at once

    def due(self, now_s: float) -> bool:
        return now_s - self._last_s >= 1.0 / self.rate_hz

    def sent(self, now_s: float) -> None:
        self._last_s = now_s
