"""Controller registry: ``make_controller(name, profile)`` for every law selectable by --controller."""
from __future__ import annotations

from typing import Callable

from heliflight.control.bbs import BBSController
from heliflight.control.zouhuo import ZouHuoController

FACTORIES: dict[str, Callable] = {
    "bbs-gpio": BBSController.from_profile,
    "bbs-do": BBSController.from_profile,
    "zouhuo": ZouHuoController.from_profile,
}


def make_controller(name: str, profile):
    """Build law ``name`` with the gains and model knowledge of ``profile``."""
    try:
        factory = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller '{name}'; available: {sorted(FACTORIES)}") from None
    return factory(profile, name)
