"""The generated scene as plain values, one-to-one with the OpenDRIVE records `xodr` writes.

Lane ids follow OpenDRIVE: negative lanes lie right of the reference line and (right-hand
traffic) drive along s, positive lanes lie left and drive against s; lane 0 is the centre lane.
"""

from __future__ import annotations

from dataclasses import dataclass

from .geometry import Pose, Segment


@dataclass(frozen=True)
class Poly3:
    """a + b*ds + c*ds^2 + d*ds^3 from `s_offset` [m] (relative to its lane section / road start)."""

    s_offset: float
    a: float
    b: float = 0.0
    c: float = 0.0
    d: float = 0.0

    @staticmethod
    def smooth_step(s_offset: float, length: float, start: float, end: float) -> Poly3:
        """Cubic from `start` to `end` over `length` [m] with zero slope at both ends."""
        delta = end - start
        return Poly3(s_offset, start, 0.0, 3.0 * delta / length**2, -2.0 * delta / length**3)

    def value(self, ds: float) -> float:
        return self.a + ds * (self.b + ds * (self.c + ds * self.d))


@dataclass(frozen=True)
class LaneSpec:
    id: int  # != 0
    widths: tuple[Poly3, ...]
    type: str = "driving"  # OpenDRIVE e_laneType: driving, bidirectional, ...
    predecessors: tuple[int, ...] = ()  # lane ids at the road's/section's start
    successors: tuple[int, ...] = ()  # lane ids at the road's/section's end


@dataclass(frozen=True)
class LaneSection:
    s: float  # [m] start along the road
    lanes: tuple[LaneSpec, ...]
    centre_mark: str = "broken"  # roadMark type of the centre lane: solid, broken, none


@dataclass(frozen=True)
class RoadLink:
    element_type: str  # "road" or "junction"
    element_id: str
    contact_point: str | None = None  # "start"/"end" of the linked road; None for junctions


@dataclass(frozen=True)
class Signal:
    """A German traffic sign (country DE) beside the road at (s, t) [m]."""

    id: str
    name: str
    s: float
    t: float
    type: str  # e.g. "205" yield, "306" priority road, "308"/"208" narrowing priority / give way
    orientation: str  # "+" valid for traffic along s, "-" against s
    lanes: tuple[int, int]  # validity fromLane, toLane


@dataclass(frozen=True)
class Road:
    id: str
    name: str
    geometry: tuple[Segment, ...]
    sections: tuple[LaneSection, ...]
    predecessor: RoadLink | None = None
    successor: RoadLink | None = None
    junction: str = "-1"
    signals: tuple[Signal, ...] = ()
    lane_offsets: tuple[Poly3, ...] = ()
    speed_kmh: float = 50.0
    role: str = ""  # roundabouts: "ring", "entry", "exit" (not written to OpenDRIVE; the Lanelet2 rules use it)

    @property
    def length(self) -> float:
        return sum(seg.length for seg in self.geometry)

    @property
    def start(self) -> Pose:
        return self.geometry[0].start

    @property
    def end(self) -> Pose:
        return self.geometry[-1].end


@dataclass(frozen=True)
class Connection:
    id: str
    incoming: str  # incoming road id
    connecting: str  # connecting road id
    contact_point: str  # where the connecting road touches the incoming road: "start" or "end"
    lane_links: tuple[tuple[int, int], ...]  # (incoming lane, connecting lane)


@dataclass(frozen=True)
class JunctionSpec:
    id: str
    name: str
    connections: tuple[Connection, ...]
    priorities: tuple[tuple[str, str], ...] = ()  # (high connecting road, low connecting road)


@dataclass(frozen=True)
class Scene:
    name: str
    roads: tuple[Road, ...]
    junctions: tuple[JunctionSpec, ...] = ()
