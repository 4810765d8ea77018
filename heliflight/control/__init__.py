"""Pure control laws and observers. Every law: reset(), update(est, ref, dt_s) -> ControlCommand,
feedback_applied(u_rad), observer_status(). The list of laws and their gain schemas:
``heliflight.control.registry`` (importing this package imports no law)."""
