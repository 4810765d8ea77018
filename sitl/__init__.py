"""Software-in-the-loop: plant models, integration, disturbances (and the MAVLink autopilot)."""


def __getattr__(name: str):
    """``sitl.Simulator`` without importing the MAVLink stack for plant-only users."""
    if name == "Simulator":
        from sitl.simulator import Simulator

        return Simulator
    raise AttributeError(f"module 'sitl' has no attribute {name!r}")
