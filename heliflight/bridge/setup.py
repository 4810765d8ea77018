"""``heliflight setup``: what an autopilot needs for offboard flight with one output, and applying it.

The requirements of each autopilot live in one table each (``_ardupilot`` / ``_px4``); docs/setup.md
explains every value. ``required_params`` and ``setup_problems`` are the pure part the bridge also
uses before arming; ``run_setup`` reads, prints the diff, and with ``apply`` writes (PARAM_SET, read
back as PARAM_VALUE), uploads ``heliflight_act.lua`` by MAVLink FTP, reboots when needed and re-checks.
With a profile's ``linkage`` (``ardupilot_parm.parameters``) ArduPilot's SERVOn_REVERSED/TRIM are
checked too, and its collective/cyclic ranges noted where they differ (``linkage_notes``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from importlib import resources
from typing import Callable, Sequence

from heliflight.bridge import mavftp
from heliflight.bridge.ardupilot_parm import SERVO_FUNCTIONS, SWASH_TYPES, ParmValue
from heliflight.bridge.link import (OUR_SYSID, AutopilotVersion, FileTransfer, Heartbeat, LinkError, ParamValue,
                                    StatusText, float_of_param, param_of_float)

SCRIPT_NAME = "heliflight_act.lua"
READY_TEXT = "heliflight_act: ready"
ARDUPILOT_SCRIPT_DIRS = ("/APM/scripts", "scripts")  # flight controller SD card (ChibiOS); SITL (run dir)
# advisory (``linkage_notes``): the firmware's own helicopter has other ranges, so a difference is a note only
ADVISORY_PARAMS = ("H_COL_MIN", "H_COL_MAX", "H_CYC_MAX", "H_COL_ANG_MIN", "H_COL_ANG_MAX")
PX4_OFFBOARD_FUNCTIONS = {"swash1": 301, "swash2": 302, "swash3": 303, "tail": 304}  # Offboard Actuator Set 1..4
HFA_TIMEOUT_MS = 100.0


@dataclass(frozen=True)
class Req:
    """One parameter requirement. ``target(now)`` is the value to write (None: fine as it is);
    ``writable`` False means a mismatch cannot be fixed remotely (setup refuses and says why)."""

    name: str
    target: Callable[[float], float | None]
    needed_text: str
    why: str
    writable: bool = True
    reboot: bool = False
    from_script: bool = False  # created by heliflight_act.lua: exists only once the script runs
    absent_ok: bool = False  # an autopilot without it has nothing to check (our SITL lists no SERVOn_TRIM)
    also: tuple[str, ...] = ()  # more parameters the verdict depends on (read too)
    target_in: Callable[[float, dict], float | None] | None = None  # verdict from all values; NaN = refuse

    def verdict(self, now: float, params: dict[str, float]) -> float | None:
        """None: fine; a number: write it; NaN: wrong and not to be fixed remotely."""
        if self.target_in is not None:
            return self.target_in(now, params)
        t = self.target(now)
        return t if t is None or self.writable else math.nan


def _equal(v: float) -> Callable[[float], float | None]:
    return lambda now: None if math.isclose(now, v, abs_tol=1e-4) else v


def _bits(mask: int) -> Callable[[float], float | None]:
    return lambda now: None if (int(now) & mask) == mask else float(int(now) | mask)


def _within(lo: float, hi: float, v: float) -> Callable[[float], float | None]:
    return lambda now: None if lo <= now <= hi else v


def _one_of(ok: tuple[float, ...], v: float) -> Callable[[float], float | None]:
    return lambda now: None if int(now) in ok else v


def _interlock(now: float, params: dict[str, float]) -> float | None:
    """RC8_OPTION 32 (motor interlock), or another channel's RCn_OPTION 32; RC8 unused (0): write 32."""
    if int(now) == 32 or any(int(params.get(n, 0)) == 32 for n in _OTHER_RC_OPTIONS):
        return None
    return 32.0 if int(now) == 0 else math.nan


_OTHER_RC_OPTIONS = tuple(f"RC{n}_OPTION" for n in range(1, 17) if n != 8)


def _linkage(linkage: Sequence[ParmValue]) -> list[Req]:
    """SERVOn_REVERSED and SERVOn_TRIM of the profile's servos, check-only, in every output."""
    out = []
    for v in linkage:
        if v.name.startswith("SERVO") and v.name.endswith(("_REVERSED", "_TRIM")):
            unit = " us" if v.name.endswith("_TRIM") else ""
            out.append(Req(v.name, _equal(v.value), f"{v.value:g}{unit}",
                           f"{v.rule}: the profile's linkage, which the firmware's mixer applies too; check-only "
                           "(fix the servo, profile or parameter by hand)", writable=False, absent_ok=True))
    return out


def _ardupilot(output: str, channels: dict[str, int] | None, swashplate: str | None,
               linkage: Sequence[ParmValue]) -> list[Req]:
    reqs = [
        Req("FRAME_CLASS", _equal(6), "6 (Heli)",
            "single-rotor helicopter frame: our mixer and laws are for one main rotor (11 dual and 13 "
            "HeliQuad have other mixers)", writable=False),
        Req("GUID_TIMEOUT", _within(0.2, 1.0, 0.5), "0.2..1 s (0.5)",
            "GUIDED without our setpoints for this long: rate/angle targets return to level with climb "
            "rate 0, velocity targets to zero (mode_guided.cpp); the factory 3 s is too long to fly blind"),
        Req("FS_GCS_ENABLE", _one_of((1, 3, 4, 5, 7), 5), "on (5 Land)",
            "GCS failsafe: our 1 Hz heartbeat stops for FS_GCS_TIMEOUT (bridge hung or link lost) -> "
            "the autopilot lands where it is (pilot-controlled modes continue, FS_OPTIONS bit 4)"),
        Req("SYSID_MYGCS", _equal(OUR_SYSID), f"{OUR_SYSID} (the bridge)",
            "the autopilot's GCS failsafe counts heartbeats and takes RC overrides from this system id "
            "only: the bridge's, so a ground station at its default 255 (MAVProxy, QGroundControl) "
            "cannot keep the failsafe from firing when the bridge dies"),
        Req("RC8_OPTION", lambda now: None, "32 (motor interlock), or RCn_OPTION 32 on another channel",
            "a TradHeli arms only with an interlock switch (rotor off when low); factory: RC8. Written "
            "only when RC8 is unused (0) and no channel is the interlock", also=_OTHER_RC_OPTIONS,
            target_in=_interlock),
    ]
    if output == "rates":
        reqs.append(Req("GUID_OPTIONS", _bits(8), "bit 3 (8) set",
                        "SET_ATTITUDE_TARGET thrust is the collective (else a climb rate)"))
    if output == "actuators":
        reqs.append(Req("SCR_ENABLE", _equal(1), "1", "Lua scripting for heliflight_act.lua (servo-level path)",
                        reboot=True))
        reqs.append(Req("HFA_TIMEOUT_MS", _equal(HFA_TIMEOUT_MS), f"{HFA_TIMEOUT_MS:g} ms",
                        "heliflight_act.lua holds each servo PWM this long; then the firmware's mixer "
                        "takes the channel back by itself", from_script=True))
        if swashplate is not None and swashplate in SWASH_TYPES:
            reqs.append(Req("H_SW_TYPE", _equal(SWASH_TYPES[swashplate]), f"{SWASH_TYPES[swashplate]} ({swashplate})",
                            "the profile's swashplate; a different one mixes differently", writable=False))
        for servo, ch in sorted((channels or {}).items(), key=lambda kv: kv[1]):
            fn = SERVO_FUNCTIONS[servo]
            reqs.append(Req(f"SERVO{ch}_FUNCTION", _equal(fn), f"{fn} ({servo})",
                            f"the profile's {servo} output; check-only (fix the wiring, profile or parameter by hand)",
                            writable=False))
    return reqs + _linkage(linkage)


def _px4(output: str, channels: dict[str, int] | None, swashplate: str | None) -> list[Req]:
    reqs = [
        Req("COM_OF_LOSS_T", _within(0.2, 1.0, 0.5), "0.2..1 s (0.5)",
            "offboard setpoints missing this long -> the offboard-loss action (COM_OBL_RC_ACT)"),
        Req("COM_OBL_RC_ACT", _one_of((0, 1, 4, 5), 0), "0 Position (or 1 Altitude, 4 Land, 5 Hold)",
            "what PX4 does on offboard loss: the pilot's position mode, never terminate/disarm"),
        Req("NAV_DLL_ACT", _one_of((1, 2, 3), 3), "3 Land (or 1 Hold, 2 Return)",
            "data-link loss (our heartbeat stops) -> land; 0 would do nothing"),
    ]
    if output == "actuators":
        for servo, ch in sorted((channels or {}).items(), key=lambda kv: kv[1]):
            fn = PX4_OFFBOARD_FUNCTIONS[servo]
            reqs.append(Req(f"PWM_MAIN_FUNC{ch}", _equal(fn), f"{fn} (Offboard Actuator Set {fn - 300})",
                            f"MAV_CMD_DO_SET_ACTUATOR index 0 param{fn - 300} drives the profile's {servo} output; "
                            "set it by hand (actuator configuration)", writable=False))
    return reqs


def requirements(flavour: str, output: str, channels: dict[str, int] | None = None,
                 swashplate: str | None = None, linkage: Sequence[ParmValue] = ()) -> list[Req]:
    """``linkage``: the profile's ``ardupilot_parm.parameters`` (ArduPilot: its SERVOn_REVERSED and
    SERVOn_TRIM are checked in every output); () without an actuators section."""
    if output not in ("rates", "actuators", "position"):
        raise ValueError(f"unknown output '{output}'; available: rates, actuators, position")
    if flavour == "ardupilot":
        return _ardupilot(output, channels, swashplate, linkage)
    if flavour == "px4":
        return _px4(output, channels, swashplate)
    raise ValueError(f"unknown autopilot flavour '{flavour}'; setup knows ardupilot and px4")


def required_params(flavour: str, output: str, channels: dict[str, int] | None = None,
                    linkage: Sequence[ParmValue] = ()) -> list[str]:
    """Names of the parameters ``setup_problems`` needs (read them with PARAM_REQUEST_READ). The
    interlock on a channel other than RC8 is seen only if its RCn_OPTION is in ``params`` too
    (``Req.also``; setup reads those when RC8_OPTION is not 32)."""
    return [r.name for r in requirements(flavour, output, channels, linkage=linkage)]


def setup_problems(flavour: str, output: str, params: dict[str, float],
                   channels: dict[str, int] | None = None, linkage: Sequence[ParmValue] = ()) -> list[str]:
    """One line per unmet requirement (a missing parameter is a problem too, unless ``absent_ok``);
    [] = ready to fly. The advisory ranges are never a problem (``linkage_notes``)."""
    out = []
    for r in requirements(flavour, output, channels, linkage=linkage):
        if r.name not in params:
            if r.absent_ok:
                continue
            hint = " (is heliflight_act.lua running?)" if r.from_script else ""
            out.append(f"{r.name} not readable{hint}: needed {r.needed_text} ({r.why})")
            continue
        if r.verdict(params[r.name], params) is not None:
            out.append(f"{r.name} = {params[r.name]:g}: needed {r.needed_text} ({r.why})")
    return out


def advisory_names(flavour: str, linkage: Sequence[ParmValue]) -> list[str]:
    """The collective/cyclic range parameters read for ``linkage_notes`` (ArduPilot only)."""
    return [v.name for v in linkage if v.name in ADVISORY_PARAMS] if flavour == "ardupilot" else []


def linkage_notes(linkage: Sequence[ParmValue], params: dict[str, float]) -> list[str]:
    """One note per collective/cyclic range parameter read with another value than the profile's.

    Advisory only: the firmware's own helicopter (copter-heli.parm) scales the collective and cyclic
    in its own way, and its mixer flies rates output correctly with that."""
    out = []
    for v in linkage:
        now = params.get(v.name)
        if v.name in ADVISORY_PARAMS and now is not None and not math.isclose(now, v.value, abs_tol=1e-3):
            out.append(f"note: {v.name} is {now:g}, the profile's linkage assumes {v.value:g} ({v.rule}): "
                       "blade-pitch values of the profile are in its own scale")
    return out


def script_bytes() -> bytes:
    return resources.files("heliflight.bridge").joinpath("lua", SCRIPT_NAME).read_bytes()


# --- talking to the autopilot -----------------------------------------------------------------


@dataclass
class Row:
    name: str
    now: str
    needed: str
    why: str
    action: str  # "ok" | "write" | "refuse" | "upload" | "after reboot"
    value: float | None = None


@dataclass
class SetupReport:
    ok: bool
    rows: list[Row] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    rebooted: bool = False
    ready_seen: bool = False
    changed: bool = False


class Session:
    """The MAVLink conversation of one setup run over a ``heliflight.bridge.link.Link``."""

    def __init__(self, link, log: Callable[[str], None] = print):
        self.link, self.log = link, log
        self.hb = None
        self.params: dict[str, float] = {}
        self.param_types: dict[str, int] = {}
        self.statustext: list[str] = []
        self.ready_seen = False
        self.bytewise: bool | None = None  # PARAM_VALUE integer encoding, from AUTOPILOT_VERSION

    def _handle(self, m) -> None:
        if isinstance(m, Heartbeat) and not m.is_gcs and (self.hb is None or m.sysid == self.hb.sysid):
            if self.hb is None:
                self.link.set_target(m.sysid, m.compid)
            self.hb = m
        elif isinstance(m, StatusText):
            self.statustext.append(m.text)
            if m.text.startswith(READY_TEXT):
                self.ready_seen = True
        elif isinstance(m, ParamValue):
            self.params[m.name] = float_of_param(m.value, m.param_type, self._bytewise())
            self.param_types[m.name] = m.param_type

    def _bytewise(self) -> bool:
        if self.bytewise is not None:
            return self.bytewise
        return self.hb is not None and self.hb.flavour == "px4"  # PX4 encodes byte-wise, ArduPilot casts

    def read_encoding(self, timeout_s: float = 1.5) -> None:
        """Ask for AUTOPILOT_VERSION: its capabilities say how integer parameters are encoded."""
        self.link.request_autopilot_version()
        m = self.pump(timeout_s, lambda m: isinstance(m, AutopilotVersion))
        if m is not None:
            self.bytewise = m.param_bytewise

    def pump(self, timeout_s: float, until: Callable[[object], bool] | None = None):
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            if self.link.heartbeat_due():
                self.link.send_heartbeat()
            m = self.link.recv(min(left, 0.1))
            if m is None:
                continue
            self._handle(m)
            if until is not None and until(m):
                return m

    def wait_heartbeat(self, timeout_s: float = 10.0):
        self.link.send_heartbeat()
        m = self.pump(timeout_s, lambda m: isinstance(m, Heartbeat) and not m.is_gcs)
        return m

    def read_params(self, names: list[str], attempts: int = 2, timeout_s: float = 0.75) -> dict[str, float]:
        """PARAM_REQUEST_READ all names at once, up to ``attempts`` rounds of ``timeout_s`` for the
        missing ones; names the autopilot does not have stay absent (costing the rounds once, not each)."""
        pending = list(dict.fromkeys(names))
        for name in pending:
            self.params.pop(name, None)
        for _ in range(attempts):
            for name in pending:
                self.link.request_param(name)
            self.pump(timeout_s, lambda m: isinstance(m, ParamValue) and all(n in self.params for n in pending))
            pending = [n for n in pending if n not in self.params]
            if not pending:
                break
        return {n: self.params[n] for n in names if n in self.params}

    def write_param(self, name: str, value: float, attempts: int = 3) -> float | None:
        """PARAM_SET, then the PARAM_VALUE the autopilot answers with; None if none came."""
        ptype = self.param_types.get(name, 9)
        for _ in range(attempts):
            self.link.set_param(name, param_of_float(value, ptype, self._bytewise()), ptype)
            if self.pump(1.0, lambda m: isinstance(m, ParamValue) and m.name == name) is not None:
                got = self.params[name]
                if math.isclose(got, value, abs_tol=1e-4):
                    return got
        got = self.read_params([name], attempts=1).get(name)
        return got

    def ftp(self) -> mavftp.FtpClient:
        def receive(timeout_s: float) -> bytes | None:
            m = self.pump(timeout_s, lambda m: isinstance(m, FileTransfer))
            return None if m is None else m.payload

        return mavftp.FtpClient(self.link.send_ftp, receive)


def find_script_dir(ftp: mavftp.FtpClient) -> str:
    """The folder ArduPilot loads scripts from, as its FTP server names it (lua_common_defs.h
    SCRIPTING_DIRECTORY: /APM/scripts on a flight controller's SD card, ./scripts on SITL)."""
    try:
        ftp.list_directory("/APM")
        return "/APM/scripts"
    except mavftp.FtpError:
        return "scripts"


def script_state(ftp: mavftp.FtpClient, script_dir: str) -> str:
    """'same' | 'different' | 'missing' for heliflight_act.lua on the autopilot (by CRC32)."""
    try:
        crc = ftp.crc32(f"{script_dir}/{SCRIPT_NAME}")
    except mavftp.FtpError as exc:
        if exc.code in (mavftp.NakCode.FILE_NOT_FOUND, mavftp.NakCode.FAIL_ERRNO):
            return "missing"
        raise
    return "same" if crc == mavftp.crc32_ardupilot(script_bytes()) else "different"


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:g}"


def plan(session: Session, flavour: str, output: str, channels, swashplate,
         linkage: Sequence[ParmValue] = ()) -> tuple[list[Row], str | None, str | None]:
    """Rows of the diff table, the script state and folder (ArduPilot actuators only); the advisory
    parameters are read too (``linkage_notes`` of ``session.params``)."""
    reqs = requirements(flavour, output, channels, swashplate, linkage)
    if session.bytewise is None:
        session.read_encoding()
    session.read_params([r.name for r in reqs] + advisory_names(flavour, linkage))
    extra = [n for r in reqs if r.also and r.name in session.params
             and r.verdict(session.params[r.name], session.params) is not None for n in r.also]
    if extra:  # e.g. the interlock on another channel than RC8
        session.read_params(extra, attempts=1, timeout_s=0.5)
    rows: list[Row] = []
    for r in reqs:
        now = session.params.get(r.name)
        if now is None:
            action = "after reboot" if r.from_script else "ok" if r.absent_ok else "refuse"
            rows.append(Row(r.name, "absent", r.needed_text, r.why, action))
            continue
        target = r.verdict(now, session.params)
        if target is None:
            rows.append(Row(r.name, _fmt(now), r.needed_text, r.why, "ok"))
        elif math.isnan(target):
            rows.append(Row(r.name, _fmt(now), r.needed_text, r.why, "refuse"))
        else:
            rows.append(Row(r.name, _fmt(now), r.needed_text, r.why, "write", target))
    state = sdir = None
    if flavour == "ardupilot" and output == "actuators":
        ftp = session.ftp()
        sdir = find_script_dir(ftp)
        state = script_state(ftp, sdir)
        if state != "same":
            rows.append(Row(f"{sdir}/{SCRIPT_NAME}", state, "uploaded (CRC32 match)",
                            "servo-level path: SET_ACTUATOR_CONTROL_TARGET -> servo outputs", "upload"))
    return rows, state, sdir


def print_table(rows: list[Row], log: Callable[[str], None]) -> None:
    w0 = max([9] + [len(r.name) for r in rows])
    w1 = max([3] + [len(r.now) for r in rows])
    w2 = max([6] + [len(r.needed) for r in rows])
    log(f"{'parameter':<{w0}}  {'now':<{w1}}  {'needed':<{w2}}  {'action':<12}  why")
    for r in rows:
        log(f"{r.name:<{w0}}  {r.now:<{w1}}  {r.needed:<{w2}}  {r.action:<12}  {r.why}")


def run_setup(open_link: Callable[[], object], output: str, channels, swashplate,
              apply: bool, log: Callable[[str], None] = print, reconnect_timeout_s: float = 30.0,
              linkage: Sequence[ParmValue] = ()) -> SetupReport:
    """Read, show, and with ``apply`` set up. ``open_link()`` opens a new Link (also after a reboot);
    ``linkage``: the profile's ``ardupilot_parm.parameters`` (checked, and noted where advisory)."""
    link = open_link()
    s = Session(link, log)
    try:
        if s.wait_heartbeat() is None:
            return SetupReport(False, problems=["no HEARTBEAT from an autopilot within 10 s"])
        flavour = s.hb.flavour
        if flavour not in ("ardupilot", "px4"):
            return SetupReport(False, problems=[f"autopilot type {flavour}: setup knows ArduPilot and PX4"])
        log(f"autopilot: {flavour}, system {s.hb.sysid}, {'ARMED' if s.hb.armed else 'disarmed'}, mode {s.hb.mode}")
        rows, state, sdir = plan(s, flavour, output, channels, swashplate, linkage)
        print_table(rows, log)
        for note in linkage_notes(linkage, s.params):
            log(note)
        refuse = [r for r in rows if r.action == "refuse"]
        todo = [r for r in rows if r.action in ("write", "upload")]
        pending = [r for r in rows if r.action == "after reboot"]
        rep = SetupReport(False, rows=rows, ready_seen=s.ready_seen)
        if refuse:
            rep.problems = [f"{r.name} = {r.now}: needed {r.needed}; {r.why}" for r in refuse]
            return rep
        if not todo and not pending:
            log("nothing to change")
            rep.ok = True
            return rep
        if not apply:
            rep.problems = [f"{len(todo) + len(pending)} change(s) needed: run again with --apply"]
            return rep
        if s.hb.armed:
            rep.problems = ["refusing to change an armed vehicle: disarm first"]
            return rep
        need_reboot = False
        reqs = {r.name: r for r in requirements(flavour, output, channels, swashplate, linkage)}
        n_text = len(s.statustext)
        for r in todo:
            if r.action != "write":
                continue
            got = s.write_param(r.name, r.value)
            if got is None or not math.isclose(got, r.value, abs_tol=1e-4):
                words = "; ".join(s.statustext[n_text:]) or "no STATUSTEXT"
                rep.problems.append(f"{r.name}: wrote {r.value:g}, the autopilot reports {_fmt(got)} ({words})")
            else:
                log(f"{r.name} = {got:g} (read back)")
                rep.changed = True
                need_reboot |= reqs[r.name].reboot
        if state is not None and state != "same":
            ftp = s.ftp()
            try:
                ftp.create_directory(sdir)
                data = script_bytes()
                ftp.upload(f"{sdir}/{SCRIPT_NAME}", data)
                if ftp.crc32(f"{sdir}/{SCRIPT_NAME}") != mavftp.crc32_ardupilot(data):
                    rep.problems.append(f"{sdir}/{SCRIPT_NAME}: CRC32 after upload does not match")
                else:
                    log(f"uploaded {sdir}/{SCRIPT_NAME} ({len(data)} bytes, CRC32 verified)")
                    rep.changed = True
                    need_reboot = True
            except mavftp.FtpError as exc:
                rep.problems.append(str(exc))
        if pending:
            need_reboot = True  # HFA_TIMEOUT_MS appears when the script starts
        if rep.problems:
            return rep
        if need_reboot:
            log("rebooting the autopilot (scripting/script changes take effect at boot)")
            link.reboot()
            try:
                s.pump(1.0, lambda m: getattr(m, "command", None) == 246)  # COMMAND_ACK, then the link drops
            except LinkError:
                pass  # the autopilot closed the connection while restarting: expected
            link.close()
            link = _reconnect(open_link, reconnect_timeout_s, log)
            if link is None:
                rep.problems.append(f"the autopilot did not come back within {reconnect_timeout_s:g} s after reboot")
                return rep
            s = Session(link, log)
            if s.wait_heartbeat() is None:
                rep.problems.append("no HEARTBEAT after reboot")
                return rep
            rep.rebooted = True
        actuators_ap = flavour == "ardupilot" and output == "actuators"
        if actuators_ap:  # scripts start a moment after boot; their parameters exist from then on
            s.pump(5.0, lambda m: s.ready_seen)
        # re-check (and write what only exists now, e.g. HFA_TIMEOUT_MS once the script runs)
        rows2, _, _ = plan(s, flavour, output, channels, swashplate, linkage)
        for r in rows2:
            if r.action == "write" and r.name in reqs and reqs[r.name].from_script:
                got = s.write_param(r.name, r.value)
                r.action = "ok" if got is not None and math.isclose(got, r.value, abs_tol=1e-4) else r.action
        if actuators_ap:
            if not s.ready_seen:
                rep.problems.append(f"script not running: no '{READY_TEXT}' after reboot "
                                    f"(autopilot said: {'; '.join(s.statustext[-5:]) or 'nothing'})")
        rep.ready_seen = s.ready_seen
        left = [r for r in rows2 if r.action != "ok"]
        if left:
            log("after setup:")
            print_table(left, log)
            rep.problems += [f"{r.name} = {r.now}: still not {r.needed}" for r in left]
        rep.ok = not rep.problems
        if rep.ok:
            log("set up" + (f"; {READY_TEXT.split(':')[0]} running" if s.ready_seen else ""))
        return rep
    finally:
        s.link.close()


def _reconnect(open_link: Callable[[], object], timeout_s: float, log: Callable[[str], None]):
    """Open the link again after a reboot (the SITL drops TCP), bounded; the first attempt after 1 s."""
    end = time.monotonic() + timeout_s
    time.sleep(1.0)
    last = ""
    while time.monotonic() < end:
        try:
            return open_link()
        except Exception as exc:  # LinkError or OSError while the autopilot restarts
            last = str(exc)
            time.sleep(0.2)
    log(f"reconnect failed: {last}")
    return None
