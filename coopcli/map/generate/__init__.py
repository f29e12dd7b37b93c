"""Parametric scenes written as real OpenDRIVE 1.7 files.

Kinds (`GeneratedKind`, values are the CLI names): main-road and right-before-left 4-arm
intersections, a t-junction, single-lane roundabouts with 3, 4 or 5 arms, a two-lane roundabout, a
roundabout with a T-junction nearby, and a road narrowing. Every kind is written as OpenDRIVE or, from
the same lanes, as Lanelet2 drawn as mapping tools draw it (`lanelet2`).
The scene centre is the origin of a local transverse Mercator frame (`<geoReference>`); every
parameter and its default lives in `GenerateParams`.

Modules: `params` (kinds, parameters), `geometry` (lines, arcs, fillets), `scene` (records as
values), `intersection` / `roundabout` / `narrowing` (builders), `xodr` (XML text), `lanelet2` (OSM text), `roundabout_junction`, `api`.
"""

from .api import FORMATS, build_scene, generate_map, write_map
from .params import GeneratedKind, GenerateParams

__all__ = ["FORMATS", "GenerateParams", "GeneratedKind", "build_scene", "generate_map", "write_map"]
