"""The data shipped with coop, found through `importlib.resources`: scenario maps, trained models, samples.

In the repository they are the top-level `maps/`, `models/` and `datasets/` (DESIGN.md's layout). This package
holds a symbolic link to each, so a checkout (editable install or PYTHONPATH) reads the repository's folders, and
a wheel carries copies of their files here (pyproject.toml `package-data`). Nothing else in coop may find these
folders through its own position in the source tree or the current folder.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from coopcli.errors import CoopError


class ShippedDataError(CoopError):
    """Shipped data that is not a folder on disk (coopcli imported from a zip file)."""


def _folder(name: str) -> Path:
    # a missing folder (a broken install) is left to the reader of its files, whose error names the path
    d = files(__name__) / name
    if not isinstance(d, Path):
        raise ShippedDataError(f"the shipped {name}/ folder is inside {d}: install coopcli unpacked (pip install)")
    return d.resolve()


def maps_dir() -> Path:
    """`maps/`: the generated scenes (`*.xodr` with their imported `*.json`) and `real/` (the paper preset's)."""
    return _folder("maps")


def shipped_maps() -> list[Path]:
    """The generated scenario maps `maps/*.json`, sorted."""
    return sorted(maps_dir().glob("*.json"))


def models_dir() -> Path:
    """`models/`: the default trained weights, one folder per model (`gap/`, `acc/`, `urgency/`)."""
    return _folder("models")


def datasets_dir() -> Path:
    """`datasets/`: small sample recordings in the inD, openDD and INTERACTION layouts."""
    return _folder("datasets")
