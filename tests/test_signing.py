"""MAVLink 2 signing: our SITL, the bridge's link, SETUP_SIGNING, and the real ArduPilot firmware.

With a key set, unsigned, wrongly signed and replayed messages get no answer; signed ones do.
The firmware part runs under ``HELIFLIGHT_ARDUPILOT_SITL=/path/to/ardupilot-sitl`` (the directory
with run.sh; instance 30, TCP 6060 SERIAL0 and 6062 SERIAL1).
"""
from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from firmware import requires_firmware
from heliflight.bridge.link import Heartbeat, Link, enable_signing, signing_counts
from heliflight.bridge.signing import SigningKeyError, read_key_file, setup_signing, write_key_file
from heliflight.cli import main
from sitl.simulator import Simulator

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(32 - i for i in range(32))


def raw_client(port: int, timeout_s: float = 5.0) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    s.settimeout(0.1)
    return s


def encoder(key: bytes | None, sysid: int = 255, link_id: int = 0):
    from heliflight.bridge.link import signing_timestamp_now

    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp_now()
    return mav


def request_version(mav) -> bytes:
    msg = mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                  0, 0, 0, 0, 0, 0)
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def acks(sock: socket.socket, key: bytes | None, wait_s: float) -> tuple[int, list]:
    """COMMAND_ACKs for REQUEST_MESSAGE seen within ``wait_s``, and every message decoded."""
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    if key is not None:
        rx.signing.secret_key = key  # verify what the SITL sends
    n, seen = 0, []
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65536)
        except socket.timeout:
            continue
        for m in rx.parse_buffer(data) or []:
            seen.append(m)
            if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE:
                n += 1
    return n, seen


def test_sitl_signing_unsigned_ignored_signed_answered_replay_ignored():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0, signing_key=KEY) as sim:
        s = raw_client(sim.tcp_port)
        s.sendall(request_version(encoder(None)))  # unsigned
        n, seen = acks(s, KEY, 1.0)
        assert n == 0
        hbs = [m for m in seen if m.get_type() == "HEARTBEAT"]
        assert hbs and all(m._signed for m in hbs)  # what the SITL sends is signed with the key
        s.sendall(request_version(encoder(OTHER_KEY)))  # wrongly signed
        assert acks(s, KEY, 1.0)[0] == 0
        good = request_version(encoder(KEY))
        s.sendall(good)
        assert acks(s, KEY, 1.0)[0] == 1
        s.sendall(good)  # the same packet again: its timestamp does not advance
        assert acks(s, KEY, 1.0)[0] == 0
        rejected = sim.server.signing.rejected
        assert rejected == {"unsigned": 1, "bad_signature": 1, "replayed": 1}
        s.close()


def test_sitl_new_stream_too_old_refused():
    with Simulator(flavour="px4", noise="none", speedup=2.0, signing_key=KEY) as sim:
        s = raw_client(sim.tcp_port)
        mav = encoder(KEY)
        mav.signing.timestamp -= 2 * 60 * 100_000  # 2 minutes in the past (the spec allows 1)
        s.sendall(request_version(mav))
        assert acks(s, KEY, 1.0)[0] == 0
        s.close()


def test_bridge_link_signs_and_rejects_unsigned():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0, signing_key=KEY) as sim:
        link = Link(f"tcp:127.0.0.1:{sim.tcp_port}")
        enable_signing(link, KEY)
        hb = None
        deadline = time.monotonic() + 3
        while hb is None and time.monotonic() < deadline:
            msg = link.recv(0.2)
            hb = msg if isinstance(msg, Heartbeat) else None
        assert hb is not None and signing_counts(link)["good"] >= 1
        link.request_param("SYSID_MYGCS")
        got = [link.recv(0.2) for _ in range(10)]
        assert any(getattr(m, "name", None) == "SYSID_MYGCS" for m in got)
        link.close()
    # a signing bridge drops an unsigned autopilot's messages
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        link = Link(f"tcp:127.0.0.1:{sim.tcp_port}")
        enable_signing(link, KEY)
        got = [link.recv(0.2) for _ in range(8)]
        assert not any(isinstance(m, Heartbeat) for m in got) and signing_counts(link)["rejected"] >= 1
        link.close()


def test_setup_signing_turns_signing_on_in_the_sitl():
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        assert setup_signing(f"tcp:127.0.0.1:{sim.tcp_port}", KEY) == 1
        s = raw_client(sim.tcp_port)
        s.sendall(request_version(encoder(None)))
        assert acks(s, KEY, 1.0)[0] == 0
        s.sendall(request_version(encoder(KEY, link_id=3)))
        assert acks(s, KEY, 1.0)[0] == 1
        s.close()


def test_setup_command_sets_up_signing_after_the_parameters(tmp_path: Path, capsys):
    key_path = tmp_path / "k.key"
    write_key_file(key_path)
    key = read_key_file(key_path)
    with Simulator(flavour="ardupilot", noise="none", speedup=2.0) as sim:
        rc = main(["setup", "--connect", f"tcp:127.0.0.1:{sim.tcp_port}", "--profile", "xcell60_wang2019",
                   "--output", "position", "--apply", "--signing-key", str(key_path)])
        assert rc == 0 and "signing set up on system 1" in capsys.readouterr().out
        s = raw_client(sim.tcp_port)
        s.sendall(request_version(encoder(None)))
        assert acks(s, key, 1.0)[0] == 0  # unsigned: no answer
        s.sendall(request_version(encoder(key, link_id=3)))
        assert acks(s, key, 1.0)[0] == 1
        s.close()


def test_key_files_and_cli(tmp_path: Path, capsys):
    path = tmp_path / "k.key"
    assert main(["keygen", str(path)]) == 0
    key = read_key_file(path)
    assert len(key) == 32 and oct(path.stat().st_mode & 0o777) == "0o600"
    assert main(["keygen", str(path)]) == 2 and "never overwrites" in capsys.readouterr().err
    (tmp_path / "bad.key").write_text("abc\n")
    with pytest.raises(SigningKeyError, match="64 hex digits"):
        read_key_file(tmp_path / "bad.key")
    assert main(["sitl", "--listen", "tcp:127.0.0.1:0", "--signing-key", str(tmp_path / "bad.key")]) == 2
    assert main(["fly", "--profile", "xcell60_wang2019", "--connect", "tcp:127.0.0.1:9",
                 "--signing-key", str(tmp_path / "none.key")]) == 2
    err = capsys.readouterr().err
    assert "--signing-key" in err and "none.key" in err
    write_key_file(path, force=True)
    assert read_key_file(path) != key


# -- the real firmware -----------------------------------------------------------------------

FIRMWARE = os.environ.get("HELIFLIGHT_ARDUPILOT_SITL")
INSTANCE = 30


@requires_firmware
def test_firmware_signing(tmp_path: Path):
    run_sh = Path(FIRMWARE) / "run.sh"
    proc = subprocess.Popen([str(run_sh), str(INSTANCE), str(tmp_path / "run")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    serial0, serial1 = 5760 + 10 * INSTANCE, 5762 + 10 * INSTANCE
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", serial1), timeout=1).close()
                break
            except OSError:
                time.sleep(0.3)
        # SERIAL0 is the trusted link (accepts unsigned): SETUP_SIGNING goes there
        assert setup_signing(f"tcp:127.0.0.1:{serial0}", KEY, timeout_s=20) == 1
        s = raw_client(serial1)
        s.sendall(request_version(encoder(None)))
        n, seen = acks(s, KEY, 2.0)
        assert n == 0
        assert any(m.get_type() == "HEARTBEAT" and m._signed for m in seen)  # the firmware signs
        s.sendall(request_version(encoder(OTHER_KEY)))
        assert acks(s, KEY, 2.0)[0] == 0
        good = request_version(encoder(KEY, link_id=7))
        s.sendall(good)
        assert acks(s, KEY, 2.0)[0] == 1
        s.sendall(good)  # replay
        assert acks(s, KEY, 2.0)[0] == 0
        s.close()
    finally:
        os.killpg(proc.pid, 15)
        proc.wait(timeout=10)
