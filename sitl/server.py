"""The SITL server: endpoints, message dispatch and pacing (lockstep or wall clock x speedup).

One thread runs ``Server.run``: a select loop over every endpoint that decodes MAVLink with
pymavlink, drives the autopilot state machine and steps the engine.
Pacing (SITL <-> bridge contract, item 3):
- free run: simulation time follows the wall clock times ``speedup``;
- free run, ``pacing="spin"`` (an autopilot on its own computer, for loop benchmarks): the server
  never sleeps (it polls its endpoints, a core's worth of CPU), computes each step ``SPIN_LEAD_S``
  ahead of its wall-clock instant and sends that step's telemetry at the instant, so the stream
  is as regular as the clock, not as the step's Python cost, and a send to it wakes no sleeping
  process on this computer. A setpoint arriving within the lead acts from the step after;
- lockstep: each received setpoint message (SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED,
  RC_CHANNELS_OVERRIDE, SET_ACTUATOR_CONTROL_TARGET, COMMAND_LONG DO_SET_ACTUATOR) is applied, then
  the simulation advances exactly ``lockstep_dt_s`` and sends ATTITUDE then LOCAL_POSITION_NED (the
  step-complete marker) stamped with the new time; other telemetry goes out when due. With no
  setpoint for 0.25 s of wall time it free-runs, so handshakes, commands and timeouts still work.
"""
from __future__ import annotations

import math
import queue
import select
import socket
import time
from concurrent.futures import Future

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from heliflight.realtime import collect_if_due, collector_in_slack, freeze_startup_objects
from sitl import params as sitl_params
from sitl.autopilot import ACCEPTED, DENIED, FAILED, FORCE_DISARM_MAGIC, UNSUPPORTED
from sitl.ftp import FtpServer
from sitl.mission import MissionRunner, MissionService, MissionStore, ned_from_global
from sitl.links import PARAM_READ_QUEUE, Link, PtyLink, SigningState, TcpLink, TcpListener, UdpLink, parse_address
from sitl.telemetry import DATA_STREAMS, MAX_RATE_HZ, TelemetryBuilder

M = mavlink
LOCKSTEP_IDLE_S = 0.25
SETPOINT_TYPES = {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "RC_CHANNELS_OVERRIDE",
                  "SET_ACTUATOR_CONTROL_TARGET"}
MARKERS = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
PACINGS = ("sleep", "spin")
SPIN_LEAD_S = 0.0008


class Server:
    def __init__(self, engine, listen=(), out=(), serial_pty: bool = False, lockstep: bool = False,
                 lockstep_dt_s: float = 0.01, speedup: float = 1.0, signing_key: bytes | None = None,
                 pacing: str = "sleep"):
        if not speedup > 0 or not math.isfinite(speedup):
            raise ValueError(f"speedup must be a positive number, got {speedup}")
        if pacing not in PACINGS:
            raise ValueError(f"pacing must be one of {', '.join(PACINGS)}, got {pacing!r}")
        if pacing == "spin" and lockstep:
            raise ValueError("pacing 'spin' paces the wall clock: it does not go with lockstep")
        n_sub = lockstep_dt_s / engine.dt_s
        if lockstep and (n_sub < 1 or abs(n_sub - round(n_sub)) > 1e-6):
            raise ValueError(f"lockstep_dt_s ({lockstep_dt_s}) must be a multiple of the {engine.dt_s} s sim step")
        self.engine = engine
        self.ap = engine.autopilot
        self.flavour = self.ap.flavour
        self.tel = TelemetryBuilder(engine)
        self.lockstep = lockstep
        self.lockstep_steps = int(round(n_sub))
        self.speedup = float(speedup)
        self.spin = pacing == "spin"
        self._held = False  # spin: a step computed ahead whose telemetry waits for its instant
        self.listeners: list[TcpListener] = []
        self.links: list[Link] = []
        self.pty: PtyLink | None = None
        self.udp_ports: list[int] = []
        self.calls: queue.Queue = queue.Queue()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self.running = False
        self.error: BaseException | None = None
        self.drop_telemetry = False
        self.heartbeats = True
        self.steps = 0
        self.on_step = None  # called after each physics step (in the server thread): truth publishers
        self.lockstep_steps_done = 0
        self._last_sp_wall = -math.inf
        self._followups: list = []
        self._cmd_frame: int | None = None  # COMMAND_INT's frame while it is answered
        self._anchor = None
        self._reboot_pending = False
        self.ftp = FtpServer(engine.files)
        self.signing = SigningState(signing_key) if signing_key else None
        self.missions = MissionService(MissionStore(self.ap.ardupilot), engine.cfg.home)
        self.ap.mission_store = self.missions.store
        self.ap.mission = MissionRunner(self.missions.store, engine.cfg.home, 2.0)
        self._n_links = 0
        try:
            for text in listen:
                a = parse_address(text)
                if a.kind == "tcp":
                    self.listeners.append(TcpListener(a))
                else:
                    link = UdpLink(a, self.flavour, listen=True)
                    self.links.append(link)
                    self.udp_ports.append(link.port)
            for text in out:
                a = parse_address(text)
                if a.kind != "udp":
                    raise ValueError(f"--out '{text}': only udp outputs are supported")
                self.links.append(UdpLink(a, self.flavour, listen=False))
            if serial_pty:
                self.pty = PtyLink(self.flavour)
                self.links.append(self.pty)
        except Exception:
            self.close()
            raise
        for link in self.links:
            self._attach(link)

    def _attach(self, link: Link) -> Link:
        """A new link: its own signing link id; signed if a key is set."""
        if self.signing is not None:
            link.set_signing(self.signing, self._n_links)
        self._n_links += 1
        return link

    @property
    def tcp_port(self) -> int | None:
        return self.listeners[0].port if self.listeners else None

    # -- main loop ----------------------------------------------------------------------------

    def run(self) -> None:
        self.running = True
        try:
            freeze_startup_objects()
            with collector_in_slack():  # no collector pause between a step and its telemetry
                while self.running:
                    self._iterate()
                    collect_if_due()
        except BaseException as exc:
            self.error = exc
            raise
        finally:
            self.running = False
            self._fail_calls()
            self.close()

    def _iterate(self) -> None:
        now = time.monotonic()
        locked = self.lockstep and now - self._last_sp_wall < LOCKSTEP_IDLE_S
        if locked:
            self._anchor = None
            timeout = LOCKSTEP_IDLE_S - (now - self._last_sp_wall)
        else:
            if self._anchor is None:
                self._anchor = (now, self.engine.t_us)
            due_us = self._anchor[1] + (now - self._anchor[0]) * self.speedup * 1e6
            timeout = 0.0 if self.spin else max(0.0, (self.engine.t_us + self.engine.dt_us - due_us) / (self.speedup * 1e6))
        if any(link.param_queue or link.param_reads for link in self.links):
            timeout = min(timeout, 0.002)  # paced parameter lists keep flowing in lockstep idle too
        rlist = [self._wake_r, *self.listeners, *self.links]
        wlist = [link for link in self.links if link.wants_write]
        try:
            readable, writable, _ = select.select(rlist, wlist, [], min(timeout, 0.05))
        except (ValueError, OSError):  # a link closed under us
            self.links = [link for link in self.links if not link.closed]
            return
        for link in writable:
            link.flush()
        for r in readable:
            if r is self._wake_r:
                try:
                    self._wake_r.recv(4096)
                except BlockingIOError:
                    pass
                continue
            if isinstance(r, TcpListener):
                new = r.accept(self.flavour)
                if new is not None:
                    self.links.append(self._attach(new))
                continue
            data = r.read()
            if data:
                for msg in r.parse(data):
                    try:
                        self._handle(r, msg)
                    except (ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
                        # a malformed message is refused loudly and never stops the simulation
                        self.ap.event(f"Rejected {msg.get_type()}: {exc}"[:50], 4)
                        self._emit_events()
        self.links = [link for link in self.links if not link.closed]
        self._send_param_lists()
        self._run_calls()
        if not (self.lockstep and time.monotonic() - self._last_sp_wall < LOCKSTEP_IDLE_S):
            self._free_run()

    def _free_run(self) -> None:
        now = time.monotonic()
        if self._anchor is None:
            self._anchor = (now, self.engine.t_us)
        due_us = self._anchor[1] + (now - self._anchor[0]) * self.speedup * 1e6
        if self.spin:
            if self._held and self.engine.t_us <= due_us:
                self._held = False
                self._emit(send_markers=False)
            lead_us = SPIN_LEAD_S * self.speedup * 1e6
            if not self._held and self.engine.t_us + self.engine.dt_us <= due_us + lead_us:
                self._compute()
                self._held = True
            if self.engine.t_us + self.engine.dt_us > due_us:
                return  # on time (or one step ahead): no catch-up
        n = 0
        while self.engine.t_us + self.engine.dt_us <= due_us and n < 400:
            if self._held:
                self._held = False
                self._emit(send_markers=False)
            self._step(send_markers=False)
            n += 1
        if n == 400:  # cannot keep up: re-anchor instead of bursting forever
            self._anchor = (time.monotonic(), self.engine.t_us)

    def _compute(self) -> None:
        self.engine.step()
        self.steps += 1
        if self.on_step is not None:
            self.on_step()

    def _emit(self, send_markers: bool) -> None:
        self._emit_events()
        self._emit_mission_progress()
        self._emit_telemetry(skip_markers=send_markers)

    def _step(self, send_markers: bool) -> None:
        self._compute()
        self._emit(send_markers)

    def _lockstep_advance(self) -> None:
        self._last_sp_wall = time.monotonic()
        for _ in range(self.lockstep_steps):
            self._step(send_markers=True)
        self.lockstep_steps_done += 1
        if not self.drop_telemetry:
            markers: dict[int, object] = {}
            for link in self.links:
                with link.batched():  # ATTITUDE then the step-complete marker, in one write
                    for mid in MARKERS:
                        if markers.get(mid) is None:
                            markers[mid] = self.tel.build(mid, link.mav)
                        if markers[mid] is not None:
                            link.send(markers[mid])

    # -- outgoing -----------------------------------------------------------------------------

    def _emit_telemetry(self, skip_markers: bool) -> None:
        t = self.engine.t_us
        built: dict[int, object] = {}
        for link in self.links:
            with link.batched():
                for mid in link.streams.due(t):
                    if skip_markers and mid in MARKERS:
                        continue
                    if mid == M.MAVLINK_MSG_ID_HEARTBEAT and not self.heartbeats:
                        continue
                    if self.drop_telemetry and mid != M.MAVLINK_MSG_ID_HEARTBEAT:
                        continue
                    if mid not in built:
                        built[mid] = self.tel.build(mid, link.mav)
                    if built[mid] is not None:
                        link.send(built[mid])

    def _emit_mission_progress(self) -> None:
        """MISSION_ITEM_REACHED then MISSION_CURRENT to every link as AUTO passes items."""
        run = self.ap.mission
        if run.reached:
            for seq in run.reached:
                self.broadcast(lambda mav, seq=seq: mav.mission_item_reached_encode(seq))
            run.reached = []
            self.broadcast(self.missions.current_msg)
        for link in self.links:  # stalled uploads: ask again
            for msg in self.missions.poll(id(link), link.mav, self.engine.t_us):
                link.send(msg)

    def _emit_events(self) -> None:
        while self.ap.events:
            sev, text = self.ap.events.pop(0)
            self.broadcast(lambda mav: mav.statustext_encode(sev, text.encode()))

    def broadcast(self, make) -> None:
        """``make(mav)`` to every link (nothing when it has nothing to say, e.g. no home yet)."""
        msg = None
        for link in self.links:
            msg = msg or make(link.mav)
            if msg is None:
                return
            link.send(msg)

    def _param_value(self, mav, name: str):
        names = list(self.ap.params)
        value, ptype = sitl_params.encode(self.flavour, name, self.ap.params[name])
        return mav.param_value_encode(name.encode(), value, ptype, len(names), names.index(name))

    # -- incoming -----------------------------------------------------------------------------

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 1)
        return ts in (0, 1)

    def _handle(self, link: Link, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.get_srcSystem() == int(self.ap.params["SYSID_MYGCS"]):
                self.ap.gcs_heartbeat(msg.get_srcSystem())
            return
        if not self._for_us(msg):
            return
        if mtype.startswith("MISSION_"):
            for out in self.missions.handle(id(link), link.mav, msg, self.engine.t_us):
                link.send(out)
            return
        handler = getattr(self, "_on_" + mtype.lower(), None)
        is_setpoint = mtype in SETPOINT_TYPES or (
            mtype == "COMMAND_LONG" and msg.command == M.MAV_CMD_DO_SET_ACTUATOR)
        if handler is not None:
            handler(link, msg)
        self._emit_events()
        if is_setpoint and self.lockstep:
            self._lockstep_advance()

    def _ack(self, link: Link, command: int, result: int) -> None:
        link.send(link.mav.command_ack_encode(command, result, 0, 0, 0, 0))

    def _on_command_long(self, link: Link, msg) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._cmd_frame = None
        self._answer(link, msg.command, p)

    def _on_command_int(self, link: Link, msg) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._cmd_frame = int(msg.frame)
        self._answer(link, msg.command, p)

    def _answer(self, link: Link, cmd: int, p: list) -> None:
        """COMMAND_ACK first, then any message the command asked for."""
        self._followups = []
        try:
            result = self._command(link, cmd, p)
        except (ValueError, OverflowError, TypeError):  # NaN/inf where an integer is needed
            self._followups = []
            result = DENIED
        self._ack(link, cmd, result)
        for msg in self._followups:
            link.send(msg)
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM and result == ACCEPTED and self.ap.armed:
            self.broadcast(lambda mav: self.tel.build(M.MAVLINK_MSG_ID_HOME_POSITION, mav))  # home set on arming
        if self._reboot_pending:
            self._reboot()

    def _reboot(self) -> None:
        """As the firmware SITL: the process restarts, so every TCP client is dropped (the
        listeners stay); other links keep their endpoint but lose their stream rates."""
        self._reboot_pending = False
        self.engine.reboot()
        self.ftp = FtpServer(self.engine.files)
        for link in self.links:
            link.flush()
            if isinstance(link, TcpLink):
                link.close()
            else:
                link.streams = type(link.streams)(self.flavour)
        self.links = [link for link in self.links if not link.closed]

    def _command(self, link: Link, cmd: int, p: list) -> int:  # noqa: C901 (a dispatch table)
        ap = self.ap
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(p[0] >= 0.5, force=p[1] == FORCE_DISARM_MAGIC)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return DENIED
            return ap.set_mode(int(p[1])) if ap.ardupilot else ap.set_mode_px4(int(p[1]), int(p[2]))
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(p[6])
        if cmd == M.MAV_CMD_NAV_LAND:
            return ap.land()
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.set_mode(ap.modes["RTL" if ap.ardupilot else "AUTO.RTL"])
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = int(p[0])
            if not self.tel.supported(mid) or not math.isfinite(p[1]):
                return DENIED
            if 0 < p[1] < 1e6 / MAX_RATE_HZ - 1:
                link.streams.set_rate(mid, MAX_RATE_HZ, self.engine.t_us)  # honoured up to 400 Hz
            else:
                link.streams.set_interval(mid, p[1], self.engine.t_us)
            return ACCEPTED
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            self._followups.append(link.mav.message_interval_encode(mid, link.streams.get_interval_us(mid)))
            return ACCEPTED
        if cmd == M.MAV_CMD_MISSION_START:
            if int(p[0]) > 0 and not self.missions.store.set_current(int(p[0])):
                return DENIED
            return ap.set_mode(ap.modes["AUTO" if ap.ardupilot else "AUTO.MISSION"])
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not self.missions.store.set_current(int(p[0])):
                return DENIED
            self._followups.append(self.missions.current_msg(link.mav))
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return self._reposition(p)
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._followups.append(self.tel.build(M.MAVLINK_MSG_ID_HOME_POSITION, link.mav))
            return ACCEPTED
        if cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else int(p[0])
            msg = self.tel.build(mid, link.mav)
            if msg is None and ap.ardupilot and mid == M.MAVLINK_MSG_ID_HOME_POSITION:
                return ACCEPTED  # measured: accepted before home is set, nothing sent
            if msg is None:
                return DENIED
            self._followups.append(msg)
            return ACCEPTED
        if cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN and ap.ardupilot:
            if int(p[0]) != 1:
                return UNSUPPORTED
            if ap.armed:  # measured: refused while armed
                return FAILED
            self._reboot_pending = True
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_ACTUATOR:
            if ap.ardupilot:
                return UNSUPPORTED
            if int(p[6]) != 0:
                return DENIED
            cur = self.engine.amap.mix(ap.setpoint.u_rad if ap.setpoint and ap.setpoint.kind == "actuators"
                                       else self.engine.u_plant).servo_norm
            norms = [float(cur[i]) if math.isnan(p[i]) else p[i] for i in range(4)]
            if not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in norms):
                return DENIED
            ap.actuator_target(self.engine.amap.servo_norm_to_u(norms))  # flown in OFFBOARD only
            return ACCEPTED
        return UNSUPPORTED

    def _reposition(self, p: list) -> int:
        """DO_REPOSITION: param2 bit 0 change mode, param4 yaw (deg, NaN = keep), lat/lon/alt in
        params 5-7 (COMMAND_INT: degE7 and the command's frame; COMMAND_LONG: degrees, AMSL).
        NaN or 0/0 keeps the current horizontal position, NaN altitude the current height."""
        est = self.engine.est
        cur = tuple(est.pos_ned_m)
        frame = self._cmd_frame
        scale = 1e-7 if frame is not None else 1.0
        lat, lon, alt = p[4] * scale, p[5] * scale, p[6]
        home = self.engine.cfg.home
        if frame in (3, 6, 11):  # GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT treated as relative
            alt = alt + home[2]
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
            n, e = cur[0], cur[1]
        else:
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                return DENIED
            n, e, _ = ned_from_global(home, lat, lon, home[2])
        d = home[2] - alt if math.isfinite(alt) else cur[2]
        yaw = math.radians(p[3]) if math.isfinite(p[3]) else None
        return self.ap.reposition((n, e, d), yaw, bool(int(p[1]) & 1) if math.isfinite(p[1]) else False)

    def _on_set_mode(self, link: Link, msg) -> None:
        result = self.ap.set_mode(int(msg.custom_mode))
        self._ack(link, M.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_set_attitude_target(self, link: Link, msg) -> None:
        self.ap.attitude_target(msg.type_mask, list(msg.q), (msg.body_roll_rate, msg.body_pitch_rate,
                                                              msg.body_yaw_rate), msg.thrust)

    def _on_set_position_target_local_ned(self, link: Link, msg) -> None:
        self.ap.position_target(msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
                                (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate)

    def _on_rc_channels_override(self, link: Link, msg) -> None:
        """Stick and switch input (ArduPilot), never servo output."""
        chans = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, 19)]
        self.ap.rc_override(msg.get_srcSystem(), chans)

    def _on_set_actuator_control_target(self, link: Link, msg) -> None:
        """PX4: normalised group 0 [roll, pitch, yaw, thrust]. ArduPilot: read only by the
        heliflight_act script, controls[i] = PWM of servo channel i+1 (ignored when it is not running)."""
        if msg.group_mlx != 0:
            return
        ap = self.ap
        if ap.ardupilot:
            if ap.lua is not None:
                ap.lua.timeout_ms = ap.params.get("HFA_TIMEOUT_MS", 100.0)
                ap.lua.apply(ap.t_us, list(msg.controls))
            return
        ap.actuator_target(self.engine.amap.controls_to_u(list(msg.controls)[:4]))

    def _on_file_transfer_protocol(self, link: Link, msg) -> None:
        """MAVLink FTP (sitl.ftp); the reply goes to the requesting system and component."""
        reply = self.ftp.handle(msg.payload)
        if reply is not None:
            link.send(link.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                             list(reply)))

    def _on_request_data_stream(self, link: Link, msg) -> None:
        if not self.ap.ardupilot:
            return
        ids = DATA_STREAMS.get(msg.req_stream_id) if msg.req_stream_id else sum(DATA_STREAMS.values(), ())
        for mid in ids or ():
            link.streams.set_rate(mid, float(msg.req_message_rate) if msg.start_stop else 0.0, self.engine.t_us)

    def _on_param_request_list(self, link: Link, msg) -> None:
        link.param_queue = list(self.ap.params)  # sent paced by _send_param_lists; a repeat restarts

    def _send_param_lists(self) -> None:
        """Queued single reads first, then the list in progress, as each link's budget allows."""
        for link in self.links:
            for queue in (link.param_reads, link.param_queue):
                if queue:
                    n = min(link.param_budget(), len(queue))
                    for name in queue[:n]:
                        link.send(self._param_value(link.mav, name))
                    del queue[:n]
                    link.spend_params(n)

    def _on_param_request_read(self, link: Link, msg) -> None:
        names = list(self.ap.params)
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if msg.param_index >= 0:
            name = names[msg.param_index] if msg.param_index < len(names) else ""
        if name in self.ap.params:
            if link.param_reads or link.param_budget() < 1:  # over budget: queued, in order
                if len(link.param_reads) < PARAM_READ_QUEUE:
                    link.param_reads.append(name)
                else:
                    link.param_dropped += 1  # a read flood: unanswered (the GCS retries)
                return
            link.spend_params(1)
            link.send(self._param_value(link.mav, name))

    def _on_param_set(self, link: Link, msg) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if name not in self.ap.params:
            self.ap.event(f"Param denied {name}: unknown parameter", 4)
            return
        value, why = sitl_params.decode(self.flavour, name, float(msg.param_value), msg.param_type)
        if why is not None:
            self.ap.event(f"Param denied {name}: {why}", 4)
        elif self.ap.param_set(name, value):
            self.broadcast(lambda mav: self._param_value(mav, name))
            return
        link.send(self._param_value(link.mav, name))  # refused: the unchanged value

    def _on_setup_signing(self, link: Link, msg) -> None:
        """SETUP_SIGNING as ArduPilot handles it (GCS_Signing.cpp): refused when armed, else the key
        is active at once on every link; an all-zero key and timestamp turn signing off. With a
        key already set, only a signed SETUP_SIGNING gets here."""
        if self.ap.armed:
            self.ap.event("ERROR: Won't setup signing when armed", 4)
            return
        key = bytes(msg.secret_key)
        self.signing = None if (not any(key) and msg.initial_timestamp == 0) else SigningState(key)
        for i, other in enumerate(self.links):
            other.set_signing(self.signing, i)
            if self.signing is not None:
                other.mav.signing.timestamp = max(other.mav.signing.timestamp, int(msg.initial_timestamp))

    def _on_timesync(self, link: Link, msg) -> None:
        if msg.tc1 == 0:
            link.send(link.mav.timesync_encode(self.engine.t_us * 1000, msg.ts1))

    # -- cross-thread calls ---------------------------------------------------------------------

    def call(self, fn):
        """Run ``fn()`` in the server thread (or here if it is not running) and return its result."""
        if not self.running:
            return fn()
        fut: Future = Future()
        self.calls.put((fn, fut))
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        return fut.result(timeout=10.0)

    def _run_calls(self) -> None:
        while True:
            try:
                fn, fut = self.calls.get_nowait()
            except queue.Empty:
                return
            try:
                fut.set_result(fn())
            except Exception as exc:  # delivered to the caller
                fut.set_exception(exc)
            self._emit_events()

    def _fail_calls(self) -> None:
        while True:
            try:
                _, fut = self.calls.get_nowait()
            except queue.Empty:
                return
            fut.set_exception(RuntimeError(f"SITL server stopped ({self.error!r})"))

    def close(self) -> None:
        self.running = False
        for ep in [*self.listeners, *self.links]:
            ep.close()
        self.listeners, self.links = [], []
        for s in (self._wake_r, self._wake_w):
            s.close()
