"""Time-domain evidence: trajectories, disturbances, the primary-secondary loop, metrics."""
