"""Pure control laws and observers. Every law: reset(), update(est, ref, dt_s) -> ControlCommand,
feedback_applied(u_rad), observer_status()."""
from heliflight.control import bbs as _bbs  # noqa: F401  (registers gain schemas)
from heliflight.control import aadrc as _aadrc  # noqa: F401,E402
from heliflight.control import aflc as _aflc  # noqa: F401,E402
from heliflight.control import zouhuo as _zouhuo  # noqa: F401,E402
from heliflight.control import ppc as _ppc  # noqa: F401
from heliflight.control import rateloop as _rateloop  # noqa: F401,E402
