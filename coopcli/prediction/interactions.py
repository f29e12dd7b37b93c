"""Moved to `coopcli.scene.interactions` (the scene layer below prediction); kept so old imports work."""

from coopcli.scene.interactions import *  # noqa: F401,F403
