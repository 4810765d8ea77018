"""A real pymavlink peer for the bridge's Link over loopback: free ports, receive helpers, a TCP pair."""
from __future__ import annotations

import socket
import time

import pytest

from heliflight.bridge.link import Link, mavutil


def free_port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def recv_type(conn, name, timeout=3.0):
    """The next ``name`` message the pymavlink peer receives."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        m = conn.recv_match(blocking=True, timeout=0.05)
        if m is not None and m.get_type() == name:
            return m
    raise AssertionError(f"no {name} within {timeout} s")


def link_recv(link, cls, peer_send=None, timeout=3.0):
    """The next typed message ``cls`` our Link receives (``peer_send()`` called each try)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if peer_send:
            peer_send()
        m = link.recv(0.05)
        if isinstance(m, cls):
            return m
    raise AssertionError(f"no {cls.__name__} within {timeout} s")


@pytest.fixture
def tcp_pair():
    """(pymavlink peer as the autopilot on tcpin, our Link connected to it)."""
    port = free_port()
    peer = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
    link = Link(f"tcp:127.0.0.1:{port}")
    link.send_heartbeat()  # the peer accepts on its first recv
    recv_type(peer, "HEARTBEAT")
    yield peer, link
    link.close()
    peer.close()
