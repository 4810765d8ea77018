"""System identification of the helicopter and its autopilot from flight logs (`heliflight identify`)."""
