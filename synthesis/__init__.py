"""Controllers and their certificates (H-infinity synthesis, admittance, LMI certificates)."""
