"""Moved to `coopcli.scene.cav` (the CAV controller is part of THE step); kept so old imports work."""

from coopcli.scene.cav import CAVParams, earliest_arrival, jerk_limit, rejects, revokes_commitment  # noqa: F401
