"""Batched scene prediction: B candidate priority sets x N vehicles rolled out over T steps.

`predict` (rollout.py) is the entry point; the per-map arrays (`SceneIndex`), the vehicles
(`SceneState`), the features and THE step live one layer below, in `coopcli.scene`.
"""
