"""Before the firmware arms: do its mixing parameters describe the airframe this physics flies?

The physics decodes servo PWM with the profile's swashplate, channels, reversal and trims
(``heliflight.bridge.ardupilot_parm``); a firmware set up for another airframe would fly a
different helicopter than the one simulated. Read over a second MAVLink port of the firmware.
"""
from __future__ import annotations

import time
from typing import Callable

from heliflight.bridge.ardupilot_parm import linkage_mismatches, parameters

MAVLINK_SERIAL2_BASE_PORT = 5763  # run.sh: SERIAL2 on tcp:127.0.0.1:(5763 + 10 N)


def param_link_of(text: str, json_port: int) -> str | None:
    """The MAVLink connection to read parameters on: ``off`` -> None, ``auto`` -> the same
    instance's SERIAL2, else the connection string as given."""
    if text == "off":
        return None
    if text == "auto":
        instance = max((json_port - 9002) // 10, 0)
        return f"tcp:127.0.0.1:{MAVLINK_SERIAL2_BASE_PORT + 10 * instance}"
    return text


def check_firmware_params(profile, conn: str, log: Callable[[str], None] = print,
                          connect_timeout_s: float = 30.0) -> list[str]:
    """Mismatches of the firmware's mixing parameters with the profile (empty: they agree, or
    the firmware could not be asked: then one line says it was not checked)."""
    from heliflight.bridge.link import Link, LinkError
    from heliflight.bridge.setup import Session

    end = time.monotonic() + connect_timeout_s
    link = None
    while link is None:
        try:
            link = Link(conn)
        except LinkError as exc:
            if time.monotonic() > end:
                log(f"heliflight physics: warning: mixing parameters not checked: {exc}")
                return []
            time.sleep(0.5)
    try:
        s = Session(link, log=lambda _t: None)
        if s.wait_heartbeat(timeout_s=max(end - time.monotonic(), 5.0)) is None:
            log(f"heliflight physics: warning: mixing parameters not checked: no heartbeat on {conn}")
            return []
        names = [v.name for v in parameters(profile)]
        have = s.read_params(names)
    except LinkError as exc:
        log(f"heliflight physics: warning: mixing parameters not checked: {exc}")
        return []
    finally:
        link.close()
    problems = linkage_mismatches(profile, have)
    if not problems:
        log(f"heliflight physics: the firmware's mixing parameters match {profile.name} ({len(have)} read on {conn})")
    return problems
