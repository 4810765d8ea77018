"""MAVLink 2 signing keys: the key file, and SETUP_SIGNING to an autopilot over a trusted link.

Key file: the 32-byte secret as 64 hex digits on one line (whitespace ignored), mode 0600. The
same file configures ``heliflight sitl --signing-key``, ``fly --signing-key`` and
``setup --signing-key``; ``heliflight keygen FILE`` makes one.

SETUP_SIGNING travels in clear: send it only over a link the vehicle trusts (ArduPilot: SERIAL0,
USB on a flight controller, always accepts unsigned messages; on other links, once a key is set,
only a SETUP_SIGNING signed with the old key is accepted). ArduPilot refuses it when armed.
"""
from __future__ import annotations

import os
import secrets
import time
from pathlib import Path

KEY_BYTES = 32


class SigningKeyError(ValueError):
    """A key file that cannot be read or written (message names the file and why)."""


def read_key_file(path: str | Path) -> bytes:
    """The 32-byte key from a file of 64 hex digits."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read signing key: {exc.strerror or exc}") from None
    try:
        text = "".join(raw.decode("ascii").split())
        key = bytes.fromhex(text)
    except (UnicodeDecodeError, ValueError):
        raise SigningKeyError(f"{p}: signing key must be {2 * KEY_BYTES} hex digits "
                              "(make one with 'heliflight keygen FILE')") from None
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"{p}: signing key must be {2 * KEY_BYTES} hex digits, got {len(text)}")
    return key


def write_key_file(path: str | Path, force: bool = False) -> bytes:
    """A new random key (``secrets``) written as 64 hex digits, mode 0600; never overwrites
    unless ``force``."""
    p = Path(path)
    key = secrets.token_bytes(KEY_BYTES)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    try:
        fd = os.open(p, flags, 0o600)
    except FileExistsError:
        raise SigningKeyError(f"{p}: exists; keygen never overwrites a key (use --force)") from None
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot write signing key: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    os.chmod(p, 0o600)
    return key


def setup_signing(connect: str, key: bytes, timeout_s: float = 10.0, baud: int = 921600) -> int:
    """Send SETUP_SIGNING with ``key`` to the autopilot on ``connect`` (a trusted link) and check
    that it took: a signed command is then acknowledged. Returns the autopilot's system id.

    The hook for ``heliflight setup --signing-key FILE``: ``setup_signing(args.connect,
    read_key_file(args.signing_key))``; raises LinkError (one line) on failure."""
    from heliflight.bridge.link import Heartbeat, Link, LinkError, enable_signing, send_setup_signing

    link = Link(connect, baud)
    try:
        deadline = time.monotonic() + timeout_s
        hb = None
        while hb is None and time.monotonic() < deadline:
            msg = link.recv(0.2)
            if isinstance(msg, Heartbeat) and msg.flavour != "other":
                hb = msg
        if hb is None:
            raise LinkError(f"{connect}: no autopilot HEARTBEAT within {timeout_s:g} s")
        link.set_target(hb.sysid, hb.compid)
        send_setup_signing(link, key)
        time.sleep(0.2)  # the autopilot stores the key before the next message
        enable_signing(link, key)
        if not _signed_ack(link, deadline):
            raise LinkError(f"{connect}: SETUP_SIGNING sent, but no signed answer to a signed command "
                            "(armed? ArduPilot refuses to set up signing while armed)")
        return hb.sysid
    finally:
        link.close()


def _signed_ack(link, deadline: float) -> bool:
    from heliflight.bridge.link import CommandAck, mavlink

    cmd = mavlink.MAV_CMD_REQUEST_MESSAGE
    while time.monotonic() < deadline:
        link.command_long(cmd, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        t_end = min(deadline, time.monotonic() + 1.0)
        while time.monotonic() < t_end:
            msg = link.recv(0.1)
            if isinstance(msg, CommandAck) and msg.command == cmd:
                return True
    return False
