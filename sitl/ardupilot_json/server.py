"""The physics side of ArduPilot's JSON SITL interface: answer every servo frame, in lockstep.

The firmware (``HELI_SITL_MODEL=json:127.0.0.1``, instance N) sends each frame to UDP
127.0.0.1:(9002 + 10 N) and waits for the reply, so the physics sets the pace: as fast as both
can compute, or paced to ``speedup`` x real time. The reply goes to the address the frame came
from. A frame count going backwards is a restarted firmware: the vehicle is put back on the ground.
No frame for ``frame_timeout_s`` after the first one: the firmware has stopped, and so does this.
"""
from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from typing import Callable

from sitl.ardupilot_json.protocol import FrameError, decode_servo_frame, encode_sensors
from sitl.ardupilot_json.vehicle import JsonVehicle

JSON_BASE_PORT = 9002


def port_of_instance(instance: int) -> int:
    return JSON_BASE_PORT + 10 * instance


@dataclass
class ServeResult:
    frames: int
    restarts: int
    reason: str  # why serving ended


class PhysicsServer:
    def __init__(self, vehicle: JsonVehicle, host: str = "127.0.0.1", port: int = JSON_BASE_PORT,
                 speedup: float | None = None, log: Callable[[str], None] = print):
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(f"the physics binds to loopback only, got {host!r}")
        self.vehicle, self.log = vehicle, log
        self.speedup = speedup
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.address = self.sock.getsockname()
        self.frames = 0
        self.restarts = 0
        self.last_count: int | None = None
        self.stop_reason: str | None = None  # set from another thread to end serving

    def close(self) -> None:
        self.sock.close()

    def serve(self, first_frame_timeout_s: float = 60.0, frame_timeout_s: float = 5.0,
              until_s: float | None = None) -> ServeResult:
        """Answer frames until the firmware stops, ``until_s`` of physics time, or ``stop_reason``."""
        t0_wall = time.monotonic()
        t0_phys = self.vehicle.t_s
        while self.stop_reason is None:
            timeout = first_frame_timeout_s if self.frames == 0 else frame_timeout_s
            self.sock.settimeout(min(timeout, 0.5))
            waited = 0.0
            while True:
                try:
                    data, addr = self.sock.recvfrom(512)
                    break
                except socket.timeout:
                    waited += 0.5
                    if self.stop_reason is not None:
                        return ServeResult(self.frames, self.restarts, self.stop_reason)
                    if waited >= timeout:
                        what = "no servo frame" if self.frames == 0 else "the firmware stopped sending servo frames"
                        return ServeResult(self.frames, self.restarts,
                                           f"{what} for {timeout:g} s on udp:{self.address[0]}:{self.address[1]} "
                                           f"(after {self.frames} frames, physics time {self.vehicle.t_s:.1f} s)")
            try:
                frame = decode_servo_frame(data)
            except FrameError as exc:
                self.log(f"ignored a datagram from {addr[0]}:{addr[1]}: {exc}")
                continue
            if self.last_count is not None and frame.frame_count < self.last_count:
                self.restarts += 1
                self.log(f"firmware restarted (frame {frame.frame_count} after {self.last_count}): "
                         "vehicle back on the ground at home")
                t_keep = self.vehicle.t_s  # the firmware's clock restarts from any time; ours stays monotonic
                self.vehicle.reset()
                self.vehicle.t_s = t_keep
            self.last_count = frame.frame_count
            reply = self.vehicle.step(frame)
            self.sock.sendto(encode_sensors(reply), addr)
            self.frames += 1
            if until_s is not None and self.vehicle.t_s >= until_s:
                return ServeResult(self.frames, self.restarts, f"physics time {until_s:g} s reached")
            if self.speedup:
                ahead = (self.vehicle.t_s - t0_phys) / self.speedup - (time.monotonic() - t0_wall)
                if ahead > 0.002:
                    time.sleep(ahead)
        return ServeResult(self.frames, self.restarts, self.stop_reason)
