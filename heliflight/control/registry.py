"""Controller registry: ``make_controller(name, profile)`` for every law selectable by --controller."""
from __future__ import annotations

from typing import Callable

from heliflight.control.aadrc import AADRCController
from heliflight.control.aflc import AFLCController
from heliflight.control.bbs import BBSController
from heliflight.control.zouhuo import ZouHuoController
from heliflight.control.ppc import PPCController
from heliflight.control.rateloop import RateLoopController

FACTORIES: dict[str, Callable] = {
    "bbs-gpio": BBSController.from_profile,
    "bbs-do": BBSController.from_profile,
    "aflc": AFLCController.from_profile,
    "aadrc": AADRCController.from_profile,
    "zouhuo": ZouHuoController.from_profile,
    "ppc": PPCController.from_profile,
    "rateloop": RateLoopController.from_profile,  # wraps one of the above (controllers.rateloop.law)
}


def make_controller(name: str, profile):
    """Build law ``name`` with the gains and model knowledge of ``profile``."""
    try:
        factory = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller '{name}'; available: {sorted(FACTORIES)}") from None
    return factory(profile, name)
