"""Moved to `coopcli.scene.state` (the scene layer below prediction); kept so old imports work."""

from coopcli.scene.state import *  # noqa: F401,F403
