"""AADRC: AFLC plus Han's nonlinear ESOs, seed 002 Sec. 3.2 (eqs. 14-24).

Each position axis i in (x, y, z) is the chain Y_i'''' = f_i + v_i (eq. 21; f_i lumps the neglected
body forces, drag, downwash, the gust H(X, u, v_raf) and model error), observed by a 5-state ESO
(eq. 22) from the measured position; yaw psi'' = f_psi + v_psi by a 3-state ESO (eq. 23). The law
(eq. 24) is AFLC's with the observer's Y, Y', Y'', Y''' (psi, psi') in place of the model's and the
extended state subtracted: v = ... - f_hat. Paper settings (Sec. 5): bandwidths 50 rad/s (x, y, z),
25 rad/s (yaw), alpha = 0.5, delta = 0.1 (x, y, z) and 0.02 (yaw). The ESO input is the virtual
input v the law commanded (b = 1). Discretisation: heliflight/control/eso.py.

Model-assisted ESO (our addition, stated): the flapping part of Table 1's 'small body forces'
(fxc = TM a1s, fyc = -TM b1s), which the approximate model (9) neglects, is known to the law from its
own cyclic and enters each position ESO as a known y'' term (the tail thrust TT stays in f and is
rejected). Without this the ESO would put the flapping force into f and the law would cancel it,
i.e. invert the true system's undamped zeros at
+-j sqrt(g / (g J / k_eff)) (~ 10-17 rad/s on the VARIO: Koo & Sastry 1998, the paper's 'periodic
orbits' of the zero dynamics), which we measured to diverge within 3 s at every step 0.005-0.02 s.

Anti-windup (ours): when an actuator saturates, the ESOs are fed the virtual input the saturated
inputs realise (nominal forward model), not the commanded one; without it the figure eight's
reference jump at 7 s saturated the cyclic and AADRC diverged within 1.2 s on the VARIO.

Known limits (measured, not hidden): at the paper's bandwidths the cancellation is sensitive to
unmodelled fast dynamics. With +-10 % parameter uncertainty on the VARIO (seeded, gust 0.5 m/s)
AADRC diverged in 1 of 6 seeds (thrust per command above nominal); AFLC flew all six. A slower
position ESO is robust: at 20 rad/s (yaw 10) the seeds fly with RMS 1.5-3.6 mm
(tests/test_vario_gust.py); at 100 rad/s even the nominal case diverges. On the Raptor-90 plant of
seed 001 (first-order flapping lag and hub forces that its linear_model lacks) AADRC diverges within
3 s at 50 rad/s. The profiles keep the paper's 50 rad/s (the reproduction); lower it for an
uncertain airframe, and let the safety layer watch this law.
"""
from __future__ import annotations

import numpy as np

from heliflight.control.aflc import AFLCController, input_map_for
from heliflight.control.eso import NonlinearESO
from heliflight.frames import wrap_pi
from heliflight.types import ObserverStatus


ESO_NAMES = ("f_x", "f_y", "f_z", "f_yaw")


class AADRCController(AFLCController):
    def __init__(self, input_map, translation_poles, yaw_poles, bw_pos: float, bw_yaw: float, alpha: float,
                 delta_pos: float, delta_yaw: float, name: str = "aadrc", rate_loop_tau_s=(0.04, 0.04, 0.08)):
        self.eso_pos = [NonlinearESO(5, bw_pos, alpha, delta_pos, name=n) for n in ESO_NAMES[:3]]
        self.eso_yaw = NonlinearESO(3, bw_yaw, alpha, delta_yaw, name=ESO_NAMES[3])
        super().__init__(input_map, translation_poles, yaw_poles, name=name, rate_loop_tau_s=rate_loop_tau_s)

    @classmethod
    def from_profile(cls, profile, name: str = "aadrc") -> "AADRCController":
        s = profile.gains(name)
        return cls(input_map_for(profile), s.translation_poles_1_s, s.yaw_poles_1_s, s.eso_bandwidth_pos_rad_s,
                   s.eso_bandwidth_yaw_rad_s, s.eso_alpha, s.eso_delta_pos_m, s.eso_delta_yaw_rad, name=name,
                   rate_loop_tau_s=s.rate_loop_tau_s)

    def reset(self) -> None:
        super().reset()
        for e in (*self.eso_pos, self.eso_yaw):
            e.initialized = False
        self._v_prev = [0.0, 0.0, 0.0, 0.0]

    def observer_status(self) -> ObserverStatus:
        est = [e.f_hat for e in (*self.eso_pos, self.eso_yaw)]
        return ObserverStatus(names=ESO_NAMES, d_hat=np.array(est), d_hat_dot=np.zeros(4))

    def _derivatives(self, est, rot, vel_frd, dt_s):
        if dt_s <= 0.0:  # first step: measured Y, Y', model Y'', Y''', no disturbance yet
            (y0, y1, y2, y3), (psi, psid) = self._model_outputs(est, rot)
            for i, e in enumerate(self.eso_pos):
                e.reset([y0[i], y1[i], y2[i], y3[i], 0.0])
            self.eso_yaw.reset([psi, psid, 0.0])
        else:
            a_bf = self.imap.body_force_accel_ned(est, rot, vel_frd, self._tm_held, self._u_prev)
            pos, v_prev, a_bf = est.pos_ned_m.tolist(), self._v_prev, a_bf.tolist()
            for i, e in enumerate(self.eso_pos):
                e.update(pos[i], v_prev[i], dt_s, known_accel=a_bf[i])
            # unwrap the measured yaw next to the estimate
            ey = self.eso_yaw
            y_hat = float(ey.x[0])
            ey.update(y_hat + wrap_pi(float(est.euler_rad[2]) - y_hat), v_prev[3], dt_s)
        y0, y1, y2, y3, f = zip(*(e.x.tolist() for e in self.eso_pos))  # per axis: Y, Y', Y'', Y''', f
        ey = self.eso_yaw.x.tolist()
        return (y0, y1, y2, y3), ey[0], ey[1], f, ey[-1]

    def _after_law(self, v_p, v_psi) -> None:
        self._v_prev = [*v_p, v_psi]
