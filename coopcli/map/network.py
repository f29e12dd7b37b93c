"""The format-neutral lane graph every map reader produces (`RoadNetwork`).

Readers (OpenDRIVE, Lanelet2, openDD) convert their file once into these values; everything
after that (scene selection, routes, conflict zones, right of way) only sees this module.
All coordinates in metres in the map's frame (see `MapFrame`), speeds in m/s.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class Sign(enum.Enum):
    """Right-of-way sign or marking that applies to traffic on a lane toward its junction."""

    YIELD = "yield"  # e.g. German sign 205, Lanelet2 de205
    STOP = "stop"  # 206
    PRIORITY = "priority"  # 301 (priority at next junction), 306 (priority road)


@dataclass(frozen=True)
class Lane:
    """One drivable lane (or lane piece) in its direction of travel.

    centerline: (n, 2) m, ordered in the direction of travel, n >= 2.
    width: (n,) m, lane width at each centerline point.
    speed_limit: m/s, or None when the map gives none.
    successors: ids of lanes a vehicle may continue onto at the end of this one.
    road_id: the source record (OpenDRIVE road, Lanelet2 lanelet, openDD lane).
    junction_id: the junction this lane belongs to, if any (OpenDRIVE connecting roads).
    opposite_of: id of the same physical lane driven the other way (a lane both directions share,
        as at a road narrowing), else None.
    sign: right-of-way sign that applies at the end of this lane, if any.
    """

    id: str
    centerline: np.ndarray
    width: np.ndarray
    speed_limit: float | None
    successors: tuple[str, ...]
    road_id: str = ""
    junction_id: str | None = None
    opposite_of: str | None = None
    sign: Sign | None = None

    def __post_init__(self) -> None:
        c = np.asarray(self.centerline, dtype=float)
        w = np.asarray(self.width, dtype=float)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
            raise ValueError(f"lane {self.id}: centerline must be (n>=2, 2), got {c.shape}")
        if w.shape != (len(c),):
            raise ValueError(f"lane {self.id}: width must be ({len(c)},), got {w.shape}")
        object.__setattr__(self, "centerline", c)
        object.__setattr__(self, "width", w)

    @property
    def length(self) -> float:
        """Length [m] along the centerline."""
        return float(np.sum(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1)))


@dataclass(frozen=True)
class Junction:
    """A junction as the map defines it (OpenDRIVE `<junction>`); lane_ids are its lanes."""

    id: str
    name: str
    lane_ids: tuple[str, ...]


@dataclass(frozen=True)
class PriorityRule:
    """Traffic on any lane of `high` has right of way over traffic on any lane of `low`.

    From OpenDRIVE junction `<priority high low>` (connecting roads) or a Lanelet2
    `right_of_way` regulatory element (right_of_way vs yield lanelets).
    source: short tag of where the rule came from, e.g. "opendrive_priority", "lanelet2_right_of_way".
    """

    high: tuple[str, ...]
    low: tuple[str, ...]
    source: str


class FrameKind(enum.Enum):
    LOCAL = "local"  # a local Cartesian frame (maybe with a projection origin)
    UTM = "utm"  # UTM easting/northing, possibly minus an origin


@dataclass(frozen=True)
class MapFrame:
    """The frame of the map's coordinates, so datasets can be aligned with it.

    kind: local or utm. proj: PROJ string of the projection (OpenDRIVE geoReference), if known.
    origin_lat/origin_lon: geodetic origin of a local projection, if any [deg].
    utm_zone: UTM zone number when kind is UTM. offset: (dx, dy) [m] already added to every
    coordinate (map = source + offset), e.g. from `--offset` or subtracting a UTM origin.
    """

    kind: FrameKind = FrameKind.LOCAL
    proj: str | None = None
    origin_lat: float | None = None
    origin_lon: float | None = None
    utm_zone: int | None = None
    offset: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class MapRepair:
    """A fault of the map file the reader worked around: `element` (e.g. "lanelet 22") was
    `action` ("dropped", "repaired", "load error") because of `reason`."""

    element: str
    action: str
    reason: str

    def __str__(self) -> str:
        return f"{self.element}: {self.action}: {self.reason}"


@dataclass(frozen=True)
class RoadNetwork:
    """All lanes of a map file, with its junctions, explicit priority rules and frame.

    traffic_lights: lane id -> the traffic light (or signal controller) that controls traffic on
    it, e.g. "signal 290" (OpenDRIVE) or "traffic_light 31" (Lanelet2). repairs: faults of the
    file the reader dropped or repaired, in file order.
    """

    lanes: dict[str, Lane]
    junctions: dict[str, Junction] = field(default_factory=dict)
    priority_rules: tuple[PriorityRule, ...] = ()
    frame: MapFrame = MapFrame()
    source_format: str = ""
    name: str = ""
    traffic_lights: dict[str, str] = field(default_factory=dict)
    repairs: tuple[MapRepair, ...] = ()

    def __post_init__(self) -> None:
        for lane in self.lanes.values():
            missing = [s for s in lane.successors if s not in self.lanes]
            if missing:
                raise ValueError(f"lane {lane.id}: unknown successors {missing}")

    def predecessors(self) -> dict[str, tuple[str, ...]]:
        """Map lane id -> ids of lanes whose successor it is."""
        pred: dict[str, list[str]] = {k: [] for k in self.lanes}
        for lane in self.lanes.values():
            for s in lane.successors:
                pred[s].append(lane.id)
        return {k: tuple(v) for k, v in pred.items()}
