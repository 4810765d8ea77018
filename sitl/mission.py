"""Missions in the SITL: the MAVLink mission protocol, AUTO and CIRCLE flight, DO_REPOSITION.

Protocol (MAVLink "Mission Protocol", https://mavlink.io/en/services/mission.html), per link:
- upload: MISSION_COUNT -> MISSION_REQUEST_INT(0..n-1) <- MISSION_ITEM_INT (or MISSION_ITEM)
  -> MISSION_ACK; a missing item is asked again after ``RETRY_S`` (at most ``RETRIES`` times);
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, then each MISSION_REQUEST_INT (or
  MISSION_REQUEST) -> MISSION_ITEM_INT (MISSION_ITEM); the GCS closes with MISSION_ACK;
- MISSION_CLEAR_ALL -> MISSION_ACK; MISSION_SET_CURRENT -> MISSION_CURRENT.
Only the plan (mission_type 0) is stored; fence and rally uploads get MAV_MISSION_UNSUPPORTED,
their downloads a count of 0. ArduPilot keeps home as item 0 (a download starts with home, an
upload's item 0 is ignored: ArduPilot AP_Mission); PX4 numbers the plan from 0.

Flight (``MissionRunner``, pure: no I/O, time from the caller): NAV_WAYPOINT (param1 hold s),
NAV_TAKEOFF, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_RETURN_TO_LAUNCH,
DO_CHANGE_SPEED; other DO_ items are passed over. Frames GLOBAL(_INT) (AMSL), GLOBAL_RELATIVE_ALT
(_INT) (above home), LOCAL_NED, MISSION. A waypoint is reached within WPNAV_RADIUS (ArduPilot) /
NAV_ACC_RAD (PX4) horizontally and 1 m vertically.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

EARTH_RADIUS_M = 6378137.0  # as sitl.engine's flat-earth conversion
RETRY_S = 1.0
RETRIES = 5

# MAV_CMD, MAV_FRAME, MAV_MISSION_RESULT (MAVLink common.xml)
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH = 16, 17, 19, 20
NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 21, 22, 178
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF}
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_REL = 0, 1, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_REL_INT = 5, 6
MISSION_ACCEPTED, MISSION_ERROR, MISSION_UNSUPPORTED_FRAME, MISSION_UNSUPPORTED = 0, 1, 2, 3
MISSION_NO_SPACE, MISSION_INVALID_SEQUENCE, MISSION_DENIED = 4, 13, 14
MAX_ITEMS = 700


@dataclass(frozen=True)
class Item:
    """One mission item as stored (MISSION_ITEM_INT fields; x/y are degE7 in global frames)."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    autocontinue: int = 1


def ned_from_global(home: tuple[float, float, float], lat_deg: float, lon_deg: float, alt_m: float) -> tuple:
    """Inverse of ``Engine.global_position`` (flat earth around home; alt AMSL)."""
    lat0, lon0, alt0 = home
    n = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    e = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return (n, e, alt0 - alt_m)


def item_target_ned(item: Item, home, current_ned) -> tuple[float, float, float]:
    """NED target of a NAV item; 0/0 lat/lon (or NaN) keeps the current horizontal position."""
    cur = tuple(current_ned)
    if item.frame == FRAME_LOCAL_NED:  # MISSION_ITEM_INT local frames: x, y in m * 1e4, z down
        return (item.x * 1e-4, item.y * 1e-4, float(item.z))
    if item.frame not in (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT):
        return cur
    alt = item.z + (home[2] if item.frame in (FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT) else 0.0)
    if item.x == 0 and item.y == 0:
        n, e = cur[0], cur[1]
    else:
        n, e, _ = ned_from_global(home, item.x * 1e-7, item.y * 1e-7, alt)
    return (n, e, home[2] - alt if math.isfinite(alt) else cur[2])


# -- the stored plan and the per-link transfer ---------------------------------------------------


@dataclass
class Transfer:
    """An upload in progress on one link."""

    count: int
    mission_type: int
    items: list = field(default_factory=list)
    next_seq: int = 0
    asked_us: int = 0
    retries: int = 0


class MissionStore:
    """The vehicle's plan plus the protocol state machine; methods return messages to send as
    (kind, fields) tuples that the server encodes, so this module needs no MAVLink codec."""

    def __init__(self, ardupilot: bool):
        self.ardupilot = ardupilot
        self.items: list[Item] = []  # the plan, numbered from 0 as on the wire (ArduPilot: 0 = home)
        self.transfers: dict[int, Transfer] = {}  # link id -> upload
        self.current = 0
        self.generation = 0  # bumps on every change (the runner restarts)

    def wire_count(self) -> int:
        return len(self.items) + (1 if self.ardupilot else 0)

    def wire_item(self, seq: int, home) -> Item | None:
        """Item ``seq`` as downloaded (ArduPilot: 0 = home, GLOBAL frame)."""
        if self.ardupilot:
            if seq == 0:
                return Item(0, FRAME_GLOBAL, NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0),  # as AP_Mission sends home
                            int(round(home[0] * 1e7)), int(round(home[1] * 1e7)), float(home[2]))
            seq -= 1
        if not 0 <= seq < len(self.items):
            return None
        it = self.items[seq]
        return Item(seq + (1 if self.ardupilot else 0), it.frame, it.command, it.params, it.x, it.y, it.z,
                    it.autocontinue)

    # upload
    def on_count(self, link_id: int, count: int, mission_type: int, now_us: int) -> list:
        if mission_type != 0:
            return [("ack", {"type": MISSION_UNSUPPORTED, "mission_type": mission_type})]
        if count < 0 or count > MAX_ITEMS:
            return [("ack", {"type": MISSION_NO_SPACE, "mission_type": 0})]
        if count == 0:
            self._store([])
            return [("ack", {"type": MISSION_ACCEPTED, "mission_type": 0})]
        self.transfers[link_id] = Transfer(count, mission_type, asked_us=now_us)
        return [("request", {"seq": 0, "mission_type": 0})]

    def on_item(self, link_id: int, item: Item, mission_type: int, now_us: int) -> list:
        tr = self.transfers.get(link_id)
        if tr is None or mission_type != tr.mission_type:
            return [("ack", {"type": MISSION_DENIED if tr is None else MISSION_ERROR, "mission_type": mission_type})]
        if item.seq != tr.next_seq:  # duplicate or out of order: ask for the one we need
            return [("request", {"seq": tr.next_seq, "mission_type": 0})]
        problem = self._check(item)
        if problem is not None:
            del self.transfers[link_id]
            return [("ack", {"type": problem, "mission_type": 0})]
        tr.items.append(item)
        tr.next_seq += 1
        tr.asked_us, tr.retries = now_us, 0
        if tr.next_seq < tr.count:
            return [("request", {"seq": tr.next_seq, "mission_type": 0})]
        del self.transfers[link_id]
        self._store(tr.items[1:] if self.ardupilot else tr.items)
        return [("ack", {"type": MISSION_ACCEPTED, "mission_type": 0})]

    def poll(self, link_id: int, now_us: int) -> list:
        """Re-request a missing item; give up (MISSION_ERROR) after ``RETRIES``."""
        tr = self.transfers.get(link_id)
        if tr is None or now_us - tr.asked_us < RETRY_S * 1e6:
            return []
        if tr.retries >= RETRIES:
            del self.transfers[link_id]
            return [("ack", {"type": MISSION_ERROR, "mission_type": 0})]
        tr.retries += 1
        tr.asked_us = now_us
        return [("request", {"seq": tr.next_seq, "mission_type": 0})]

    def _check(self, item: Item) -> int | None:
        if item.command in NAV_COMMANDS and item.frame not in (
                FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT, FRAME_LOCAL_NED, FRAME_MISSION):
            return MISSION_UNSUPPORTED_FRAME
        if item.command in NAV_COMMANDS and not math.isfinite(item.z):  # NaN is "unused" in DO_ items
            return MISSION_ERROR
        if item.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT) and (
                abs(item.x) > 900_000_000 or abs(item.y) > 1_800_000_000):
            return MISSION_ERROR
        return None

    def _store(self, items: list[Item]) -> None:
        self.items = [Item(i, it.frame, it.command, it.params, it.x, it.y, it.z, it.autocontinue)
                      for i, it in enumerate(items)]
        self.current = 0
        self.generation += 1

    def clear(self, mission_type: int) -> list:
        if mission_type == 0:
            self._store([])
        return [("ack", {"type": MISSION_ACCEPTED, "mission_type": mission_type})]

    def set_current(self, wire_seq: int) -> bool:
        seq = wire_seq - (1 if self.ardupilot else 0)
        if not 0 <= seq < max(len(self.items), 1):
            return False
        self.current = seq
        self.generation += 1
        return True

    def wire_current(self) -> int:
        return self.current + (1 if self.ardupilot else 0)


# -- flying it -----------------------------------------------------------------------------------


@dataclass
class Target:
    """What the autopilot's position controller should do this step."""

    pos_ned_m: tuple
    yaw_rad: float | None = None
    land: bool = False
    rtl: bool = False
    speed_m_s: float | None = None


class MissionRunner:
    """Steps through the stored plan; ``update`` returns the target and any item reached."""

    def __init__(self, store: MissionStore, home, accept_radius_m: float):
        self.store = store
        self.home = home
        self.accept_radius_m = accept_radius_m
        self.generation = -1
        self.target: tuple | None = None
        self.hold_until_us: int | None = None
        self.speed_m_s: float | None = None
        self.reached: list[int] = []  # wire seqs reached since the last call (for MISSION_ITEM_REACHED)
        self.last_target: tuple | None = None  # where the last NAV item was
        self.finished = False

    def _restart(self) -> None:
        self.generation = self.store.generation
        self.target = None
        self.last_target = None
        self.hold_until_us = None
        self.finished = False

    def update(self, t_us: int, pos_ned, yaw_rad: float) -> Target:
        st = self.store
        if self.generation != st.generation:
            self._restart()
        for _ in range(len(st.items) + 1):  # pass over DO items in one step
            if st.current >= len(st.items):  # done: hold over the last position target
                self.finished = True
                if self.last_target is None:
                    self.last_target = tuple(pos_ned)
                return Target(self.last_target, None)
            it = st.items[st.current]
            if it.command not in NAV_COMMANDS:
                if it.command == DO_CHANGE_SPEED and it.params[1] > 0:
                    self.speed_m_s = float(it.params[1])
                self._advance(it)
                continue
            return self._nav(t_us, it, pos_ned, yaw_rad)
        return Target(tuple(pos_ned), yaw_rad)

    def _advance(self, it: Item) -> None:
        if self.target is not None:
            self.last_target = self.target
        self.reached.append(it.seq + (1 if self.store.ardupilot else 0))
        self.store.current += 1
        self.target = None
        self.hold_until_us = None

    def _nav(self, t_us: int, it: Item, pos_ned, yaw_rad: float) -> Target:
        if it.command == NAV_RETURN_TO_LAUNCH:
            return Target(tuple(pos_ned), yaw_rad, rtl=True)
        if self.target is None:
            tgt = item_target_ned(it, self.home, pos_ned)
            if it.command == NAV_TAKEOFF:
                tgt = (pos_ned[0], pos_ned[1], tgt[2])
            self.target = tgt
        tgt = self.target
        if it.command == NAV_LAND:
            return Target((tgt[0], tgt[1], pos_ned[2]), yaw_rad, land=True)
        d_xy = math.hypot(tgt[0] - pos_ned[0], tgt[1] - pos_ned[1])
        d_z = abs(tgt[2] - pos_ned[2])
        radius = self.accept_radius_m if it.command != NAV_TAKEOFF else math.inf
        if it.command == NAV_WAYPOINT and it.params[1] > 0:  # param2: the item's acceptance radius
            radius = float(it.params[1])
        yaw = math.atan2(tgt[1] - pos_ned[1], tgt[0] - pos_ned[0]) if d_xy > 2.0 else None
        if d_xy <= radius and d_z < 1.0:
            if it.command == NAV_LOITER_UNLIM:
                return Target(tgt, yaw, speed_m_s=self.speed_m_s)
            hold_s = it.params[0] if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
            if self.hold_until_us is None:
                self.hold_until_us = t_us + int(max(hold_s, 0.0) * 1e6)
            if t_us >= self.hold_until_us:
                self._advance(it)
        return Target(tgt, yaw, speed_m_s=self.speed_m_s)


# -- CIRCLE ----------------------------------------------------------------------------------------


@dataclass
class Circle:
    """ArduCopter CIRCLE: the centre lies CIRCLE_RADIUS ahead of the vehicle on entry; the
    vehicle flies round it at CIRCLE_RATE (deg/s, positive clockwise seen from above), nose in."""

    center_ne_m: tuple
    radius_m: float
    rate_rad_s: float
    angle_rad: float
    alt_ned_m: float

    @classmethod
    def enter(cls, pos_ned, yaw_rad: float, radius_m: float, rate_deg_s: float) -> "Circle":
        c = (pos_ned[0] + radius_m * math.cos(yaw_rad), pos_ned[1] + radius_m * math.sin(yaw_rad))
        return cls(c, radius_m, math.radians(rate_deg_s), yaw_rad + math.pi, pos_ned[2])

    def step(self, dt_s: float) -> tuple[tuple, tuple, float]:
        """(target NED, velocity feed-forward NED, yaw) after ``dt_s``."""
        self.angle_rad += self.rate_rad_s * dt_s
        a, r, w = self.angle_rad, self.radius_m, self.rate_rad_s
        pos = (self.center_ne_m[0] + r * math.cos(a), self.center_ne_m[1] + r * math.sin(a), self.alt_ned_m)
        vel = (-r * w * math.sin(a), r * w * math.cos(a), 0.0)
        return pos, vel, math.remainder(a + math.pi, 2 * math.pi)


# -- the autopilot's AUTO and CIRCLE steps (called from Autopilot._fly_mode) ---------------------


def accept_radius_m(ap) -> float:
    return ap.params["WPNAV_RADIUS"] / 100.0 if ap.ardupilot else ap.params["NAV_ACC_RAD"]


def fly_auto(ap, est) -> list[float]:
    """One AUTO (ArduPilot) / AUTO.MISSION (PX4) step: the runner's target through the
    autopilot's position controller; landing disarms, RTL switches mode, the end holds."""
    run = ap.mission
    run.accept_radius_m = accept_radius_m(ap)
    tgt = run.update(ap.t_us, tuple(est.pos_ned_m), est.euler_rad[2])
    if tgt.rtl:
        ap._enter(ap.modes["RTL" if ap.ardupilot else "AUTO.RTL"])
        return ap._fly_mode(est)
    if tgt.land:
        if ap.landed and ap._landed_since_us is not None and ap.t_us - ap._landed_since_us > 1_000_000:
            ap.armed = False
            ap.event("Mission: landed, disarming")
            run._advance(ap.mission_store.items[ap.mission_store.current])
            return [float(ap.amap.dcol_from_thrust01(0.0)), 0.0, 0.0, 0.0]
        speed = ap.params["LAND_SPEED"] / 100.0 if ap.ardupilot else ap.params["MPC_LAND_SPEED"]
        from sitl.autopilot import Hold

        return ap._land_cmd(est, Hold(tgt.pos_ned_m, est.euler_rad[2] if tgt.yaw_rad is None else tgt.yaw_rad), speed)
    pos = tgt.pos_ned_m
    if est.pos_ned_m[2] > -1.0 and pos[2] < est.pos_ned_m[2] - 1.0:  # on the ground: climb first
        pos = (est.pos_ned_m[0], est.pos_ned_m[1], pos[2])
    return ap.ctl.position(est, pos, yaw_rad=tgt.yaw_rad)


def fly_circle(ap, est) -> list[float]:
    """One ArduCopter CIRCLE step (CIRCLE_RADIUS cm, CIRCLE_RATE deg/s)."""
    if ap.circle is None:
        ap.circle = Circle.enter(tuple(est.pos_ned_m), est.euler_rad[2], ap.params["CIRCLE_RADIUS"] / 100.0,
                                 ap.params["CIRCLE_RATE"])
    pos, vel, yaw = ap.circle.step(ap.dt_s)
    return ap.ctl.position(est, pos, vel, yaw_rad=yaw, yaw_rate_ff=ap.circle.rate_rad_s)


# -- the server side: MISSION_* messages to and from one link -------------------------------------

GLOBAL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT)


def _item_from_int(msg) -> Item:
    return Item(int(msg.seq), int(msg.frame), int(msg.command), (msg.param1, msg.param2, msg.param3, msg.param4),
                int(msg.x), int(msg.y), float(msg.z), int(msg.autocontinue))


def _item_from_float(msg) -> Item:
    """MISSION_ITEM (float x/y: degrees in global frames, metres in local ones)."""
    scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1e4
    x, y = float(msg.x), float(msg.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError("non-finite mission item position")
    return Item(int(msg.seq), int(msg.frame), int(msg.command), (msg.param1, msg.param2, msg.param3, msg.param4),
                int(round(x * scale)), int(round(y * scale)), float(msg.z), int(msg.autocontinue))


class MissionService:
    """Answers the mission protocol; ``handle`` returns the messages to send back on the link."""

    def __init__(self, store: MissionStore, home):
        self.store = store
        self.home = home
        self.peers: dict[int, tuple[int, int]] = {}  # link id -> (sysid, compid) of the uploader

    def _encode(self, mav, peer: tuple[int, int], kind: str, f: dict):
        ts, tc = peer
        if kind == "ack":
            return mav.mission_ack_encode(ts, tc, f["type"], f["mission_type"])
        if kind == "request":
            return mav.mission_request_int_encode(ts, tc, f["seq"], f["mission_type"])
        raise ValueError(kind)

    def _item_msg(self, mav, peer, it: Item, mission_type: int, use_int: bool):
        cur = int(it.seq == self.store.wire_current())
        args = (peer[0], peer[1], it.seq, it.frame, it.command, cur, it.autocontinue, *it.params)
        if use_int:
            return mav.mission_item_int_encode(*args, it.x, it.y, it.z, mission_type)
        scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1e-4
        return mav.mission_item_encode(*args, it.x * scale, it.y * scale, it.z, mission_type)

    def handle(self, link_id: int, mav, msg, now_us: int) -> list:
        t = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0))
        st = self.store
        out: list = []
        if t == "MISSION_COUNT":
            self.peers[link_id] = peer
            out = st.on_count(link_id, int(msg.count), mtype, now_us)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            try:
                item = _item_from_int(msg) if t == "MISSION_ITEM_INT" else _item_from_float(msg)
            except (ValueError, OverflowError):
                out = [("ack", {"type": MISSION_ERROR, "mission_type": mtype})]
            else:
                out = st.on_item(link_id, item, mtype, now_us)
        elif t == "MISSION_REQUEST_LIST":
            return [mav.mission_count_encode(peer[0], peer[1], st.wire_count() if mtype == 0 else 0, mtype)]
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            it = st.wire_item(int(msg.seq), self.home) if mtype == 0 else None
            if it is None:
                out = [("ack", {"type": MISSION_INVALID_SEQUENCE, "mission_type": mtype})]
            else:
                return [self._item_msg(mav, peer, it, mtype, t == "MISSION_REQUEST_INT")]
        elif t == "MISSION_CLEAR_ALL":
            out = st.clear(mtype)
        elif t == "MISSION_SET_CURRENT":
            if st.set_current(int(msg.seq)):
                return [self.current_msg(mav)]
            out = [("ack", {"type": MISSION_INVALID_SEQUENCE, "mission_type": 0})]
        return [self._encode(mav, peer, kind, f) for kind, f in out]

    def poll(self, link_id: int, mav, now_us: int) -> list:
        """Re-requests for a stalled upload on this link."""
        if link_id not in self.store.transfers:
            return []
        peer = self.peers.get(link_id, (255, 190))
        return [self._encode(mav, peer, kind, f) for kind, f in self.store.poll(link_id, now_us)]

    def current_msg(self, mav):
        return mission_current(self.store, mav)


def mission_current(store: MissionStore, mav):
    """MISSION_CURRENT: current item, total, MISSION_STATE (1 no mission, 2 not started, 3 active,
    5 complete)."""
    state = 1 if not store.items else (5 if store.current >= len(store.items) else (3 if store.current else 2))
    return mav.mission_current_encode(store.wire_current(), store.wire_count(), state, 0)
