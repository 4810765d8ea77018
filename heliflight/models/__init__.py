"""Model knowledge shared by controllers (nominal parameters) and the SITL plants (truth)."""
