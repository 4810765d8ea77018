"""Our airframes as the physics of the real ArduPilot firmware (its JSON SITL interface).

``protocol`` (the wire format), ``vehicle`` (plant + servos + rotor + wind + ground, no I/O),
``server`` (the UDP lockstep loop), ``firmware_check`` (the firmware's parameters against the profile).
"""
