"""Pure control laws and observers. Every law: reset(est), update(est, ref, dt_s) -> ControlCommand."""
