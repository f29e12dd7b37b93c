"""Moved to `coopcli.scene.features` (the scene layer below prediction); kept so old imports work."""

from coopcli.scene.features import *  # noqa: F401,F403
