"""Pieces shared by the scene builders: two-lane arm roads, one-lane connecting roads, lane paths."""

from __future__ import annotations

import math

from .geometry import Pose, Segment, chain, polar
from .params import GenerateParams
from .scene import LaneSection, LaneSpec, Poly3, Road, RoadLink

_PATH_STEP = 0.5  # [m] sampling step of lane centrelines used for conflict tests


def arm_road(road_id: str, name: str, angle: float, inner: float, params: GenerateParams, junction_id: str) -> Road:
    """A two-lane road on the ray at `angle` [rad], from `params.arm_length` inward to `inner` [m].

    s runs toward the scene centre: lane -1 enters the junction, lane +1 leaves it; the road's
    end touches the junction.
    """
    x, y = polar(params.arm_length, angle)
    geometry = chain(Pose(x, y, angle + math.pi), [(params.arm_length - inner, 0.0)])
    w = (Poly3(0.0, params.lane_width),)
    section = LaneSection(0.0, (LaneSpec(1, w), LaneSpec(-1, w)))
    return Road(road_id, name, geometry, (section,), successor=RoadLink("junction", junction_id),
                speed_kmh=params.speed_limit_kmh)  # fmt: skip


def connecting_road(
    road_id: str,
    name: str,
    geometry: tuple[Segment, ...],
    junction_id: str,
    incoming: tuple[str, str, int],
    outgoing: tuple[str, str, int],
    widths: tuple[float, float],
    params: GenerateParams,
    role: str = "",
) -> Road:
    """A one-lane (lane -1) junction road; incoming/outgoing: (road id, its contact point, its lane)."""
    length = sum(seg.length for seg in geometry)
    w0, w1 = widths
    width = Poly3(0.0, w0) if w0 == w1 else Poly3.smooth_step(0.0, length, w0, w1)
    lane = LaneSpec(-1, (width,), predecessors=(incoming[2],), successors=(outgoing[2],))
    return Road(
        road_id, name, geometry, (LaneSection(0.0, (lane,), centre_mark="none"),),
        predecessor=RoadLink("road", incoming[0], incoming[1]), successor=RoadLink("road", outgoing[0], outgoing[1]),
        junction=junction_id, speed_kmh=params.speed_limit_kmh, role=role,
    )  # fmt: skip


def right_lane_path(road: Road, step: float = _PATH_STEP) -> list[tuple[float, float]]:
    """Centreline points of lane -1 of a single-section constant-offset road (lane starts at t=0)."""
    (section,) = road.sections
    lane = next(ln for ln in section.lanes if ln.id == -1)
    (width,) = lane.widths
    points: list[tuple[float, float]] = []
    s0 = 0.0
    for seg in road.geometry:
        n = max(int(math.ceil(seg.length / step)), 1)
        for i in range(n + 1):
            ds = seg.length * i / n
            p = seg.pose_at(ds)
            half = width.value(s0 + ds) / 2.0
            points.append((p.x + half * math.sin(p.heading), p.y - half * math.cos(p.heading)))
        s0 += seg.length
    return points
