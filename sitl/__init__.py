"""Software-in-the-loop: plant models, integration, disturbances (and the MAVLink autopilot)."""
