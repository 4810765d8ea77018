"""The validated airframe profiles, their ArduPilot parameter files and provenance (data only:
``heliflight.profile.load_profile(NAME)`` finds them here, in a source tree or an installed wheel)."""
