"""`generate_map` (scene kind + parameters -> OpenDRIVE or Lanelet2 text) and `write_map` (atomic file write)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from coopcli.errors import OutputExistsError
from coopcli.fileio import atomic_write_text

from .intersection import build_intersection
from .lanelet2 import to_lanelet2
from .narrowing import build_narrowing
from .params import GeneratedKind, GenerateParams
from .roundabout import build_roundabout
from .roundabout_junction import build_roundabout_junction
from .scene import Scene
from .xodr import to_xodr

_ROUNDABOUT_ARMS = {GeneratedKind.ROUNDABOUT_3: 3, GeneratedKind.ROUNDABOUT_4: 4, GeneratedKind.ROUNDABOUT_5: 5}
FORMATS = ("opendrive", "lanelet2")  # the first is the default


def build_scene(kind: GeneratedKind, params: GenerateParams | None = None) -> Scene:
    """The scene of `kind` as values (roads, junctions) before serialization."""
    params = params or GenerateParams()
    name = kind.value
    if kind is GeneratedKind.MAIN_ROAD:
        return build_intersection(name, params, t_junction=False, priority=True)
    if kind is GeneratedKind.T_JUNCTION:
        return build_intersection(name, params, t_junction=True, priority=True)
    if kind is GeneratedKind.RIGHT_BEFORE_LEFT:
        return build_intersection(name, params, t_junction=False, priority=False)
    if kind in _ROUNDABOUT_ARMS:
        return build_roundabout(name, _ROUNDABOUT_ARMS[kind], params)
    if kind is GeneratedKind.ROUNDABOUT_TWO_LANE:
        return build_roundabout(name, 4, params, lanes=2)
    if kind is GeneratedKind.ROUNDABOUT_JUNCTION:
        return build_roundabout_junction(name, params)
    if kind is GeneratedKind.NARROWING:
        return build_narrowing(name, params)
    raise ValueError(f"unknown generated kind {kind!r}")


def generate_map(kind: GeneratedKind, params: GenerateParams | None = None, fmt: str = "opendrive") -> str:
    """OpenDRIVE 1.7 or Lanelet2 OSM text of the scene `kind`; the same input always gives the same text.

    Lanelet2: the lanes of the OpenDRIVE text as coop reads them, drawn as in `lanelet2.py`; lat/lon
    around (`params.origin_lat`, `params.origin_lon`), the `--origin` to import it with."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown map format {fmt!r} (one of {', '.join(FORMATS)})")
    params = params or GenerateParams()
    scene = build_scene(kind, params)
    xodr = to_xodr(scene, params)
    if fmt == "opendrive":
        return xodr
    from coopcli.map.opendrive import read_opendrive

    with tempfile.TemporaryDirectory(prefix="coop-generate-") as tmp:
        path = Path(tmp) / f"{kind.value}.xodr"
        path.write_text(xodr, encoding="utf-8")
        net = read_opendrive(path)
    return to_lanelet2(scene, net, params)


def write_map(kind: GeneratedKind, path: str | os.PathLike[str], params: GenerateParams | None = None, *,
              force: bool = False, fmt: str = "opendrive") -> Path:  # fmt: skip
    """Write `generate_map(kind, params, fmt)` to `path` atomically (temp file in the same folder + rename).

    Raises OutputExistsError when `path` exists and not `force`. Returns the path written.
    """
    target = Path(path)
    if target.exists() and not force:
        raise OutputExistsError("exists; pass --force to overwrite", path=str(target))
    text = generate_map(kind, params, fmt)
    atomic_write_text(target, text)
    return target
