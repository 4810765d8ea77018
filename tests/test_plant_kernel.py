"""The compiled seed-000 plant kernel against the Python definitions it mirrors."""
from __future__ import annotations

import numpy as np

from heliflight.profile import load_profile
from sitl.disturbance_scaling import ScaledDisturbance
from sitl.disturbances import Wang2019Disturbance
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant
from sitl.plants.wang2019_kernel import wang2019_disturbance
from sitl.plants.wang2019 import _kernel_disturbance


def test_kernel_disturbance_equals_python_profiles():
    ts = np.linspace(0.0, 200.0, 20011)
    for fn in (Wang2019Disturbance(), Wang2019Disturbance(t_start_s=8.0, scale=0.5),
               ScaledDisturbance(Wang2019Disturbance(), 0.35 / 8.2, 6.9e-4 / 0.18)):
        mode, dp = _kernel_disturbance(fn)
        out = np.empty(6)
        for t in ts:
            wang2019_disturbance(float(t), dp, out)
            np.testing.assert_allclose(out, fn(float(t)), rtol=0, atol=1e-12)


def test_tabulated_disturbance_path_equals_compiled_one():
    """A disturbance the kernel does not know is evaluated in Python at the RK4 stage times."""
    prof = load_profile("xcell60_wang2019")
    known = Wang2019Disturbance(t_start_s=1.0)
    plant_k = make_plant(prof, np.random.default_rng(3), 0.1, known)
    plant_t = make_plant(prof, np.random.default_rng(3), 0.1, lambda t: known(t))
    x = [0.1, -0.2, -5.0, 0.5, 0.2, -0.1, 0.05, -0.04, 0.3, 0.1, -0.2, 0.05]
    u = [0.01, -0.02, 0.015, 0.03]
    xa, xb = list(x), list(x)
    for k in range(100):
        xa = integrate_zoh(plant_k, 0.02 * k, xa, u, 0.02, 0.002)
        xb = integrate_zoh(plant_t, 0.02 * k, xb, u, 0.02, 0.002)
    np.testing.assert_allclose(xa, xb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant_k.true_disturbances(1.5, xa, u), plant_t.true_disturbances(1.5, xa, u), atol=1e-12)
