"""The bridge: one flight of a law on a real autopilot over MAVLink.

Data flow: ``link`` -> ``estimate`` -> ``loop`` -> law (``heliflight.control``) -> ``safety`` ->
``output`` -> ``link``; ``flight`` wires them with start-up and hand-back; autopilot-specific
start-up and hand-back live in ``ardupilot`` and ``px4``; ``missions`` builds references.
"""
from heliflight.bridge.flight import Bridge, BridgeConfig, BridgeError, FlightResult

__all__ = ["Bridge", "BridgeConfig", "BridgeError", "FlightResult"]
