"""Moved to `coopcli.scene.index` (the scene layer below prediction); kept so old imports work."""

from coopcli.scene.index import *  # noqa: F401,F403
