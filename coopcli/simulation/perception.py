"""Moved to `coopcli.scene.perception`; kept so old imports work."""

from coopcli.scene.perception import FAR, MapTables, Perception, map_tables, perceive  # noqa: F401
