"""Pure control laws and observers. Every law: reset(), update(est, ref, dt_s) -> ControlCommand,
feedback_applied(u_rad), observer_status()."""
from heliflight.control import bbs as _bbs  # noqa: F401  (registers gain schemas)
from heliflight.control import zouhuo as _zouhuo  # noqa: F401,E402
