"""Roundabouts with evenly spaced arms and one or more ring lanes, modelled as RoadRunner/CARLA do.

The ring (counter-clockwise, right-hand traffic) is cut into ring roads between the arms and one
junction per arm. Ring roads have their reference line on the ring's inner edge and lanes -1 (inner)
to -n (outer) outward of it, so they drive along s, counter-clockwise. Junction k spans the ring arc
[theta_k - alpha, theta_k + alpha] and holds, for every ring lane m, three connecting roads:
ring -> ring (continuing on lane m), arm -> ring (entry onto lane m, ending at theta_k + alpha) and
ring -> arm (exit from lane m, starting at theta_k - alpha). A connecting road for ring lane m has its
reference line on that lane's inner edge, so its lane -1 lies on the ring lane. Entry and exit are
line-arc G1 fillets, so the two directions of an arm flare apart toward the ring; on a two-lane ring
the entry onto and the exit from the inner lane cross the outer lane. No priority records:
importers infer circulating-first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .common import arm_road, connecting_road
from .geometry import Pose, chain, fillet, polar
from .params import GenerateParams
from .scene import Connection, JunctionSpec, LaneSection, LaneSpec, Poly3, Road, RoadLink, Scene


@dataclass(frozen=True)
class RingShape:
    """The ring's geometry: inner edge radius [m], lanes, scene centre to the arms' ends [m]."""

    inner_radius: float
    lanes: int
    entry_distance: float


def arm_angles(n_arms: int) -> tuple[float, ...]:
    """Directions [rad] of the arms from the centre: evenly spaced, the first one east."""
    return tuple(2.0 * math.pi * k / n_arms for k in range(n_arms))


def _ring_pose(radius: float, angle: float) -> Pose:
    x, y = polar(radius, angle)
    return Pose(x, y, angle + math.pi / 2.0)


def ring_shape(params: GenerateParams, lanes: int) -> RingShape:
    """The one-lane ring of `params` or its two-lane ring (`two_lane_*` parameters)."""
    if lanes == 1:
        return RingShape(params.ring_inner_radius, 1, params.roundabout_entry_distance)
    return RingShape(params.two_lane_inner_radius, lanes, params.two_lane_entry_distance)


def build_roundabout(name: str, n_arms: int, params: GenerateParams, lanes: int = 1) -> Scene:
    shape = ring_shape(params, lanes)
    rho, alpha, w_ring, w_arm = shape.inner_radius, params.roundabout_junction_half_angle, params.ring_lane_width, params.lane_width
    angles = arm_angles(n_arms)
    junction_ids = [str(1000 + k + 1) for k in range(n_arms)]
    arms = [
        arm_road(str(k + 1), f"arm_{k + 1}", angle, shape.entry_distance, params, junction_ids[k])
        for k, angle in enumerate(angles)
    ]
    ring_width = (Poly3(0.0, w_ring),)
    rings: list[Road] = []
    for k, angle in enumerate(angles):
        sweep = 2.0 * math.pi / n_arms - 2.0 * alpha
        geometry = chain(_ring_pose(rho, angle + alpha), [(rho * sweep, 1.0 / rho)])
        ring_lanes = tuple(LaneSpec(-(m + 1), ring_width) for m in range(lanes))
        rings.append(
            Road(str(11 + k), f"ring_{k + 1}_{(k + 1) % n_arms + 1}", geometry,
                 (LaneSection(0.0, ring_lanes, centre_mark="solid"),),
                 predecessor=RoadLink("junction", junction_ids[k]),
                 successor=RoadLink("junction", junction_ids[(k + 1) % n_arms]), speed_kmh=params.speed_limit_kmh,
                 role="ring")
        )  # fmt: skip

    connecting: list[Road] = []
    junctions: list[JunctionSpec] = []
    for k, angle in enumerate(angles):
        arm, ring_in, ring_out, jid = arms[k], rings[k - 1], rings[k], junction_ids[k]
        connections: list[Connection] = []
        for m in range(lanes):
            lane, radius = -(m + 1), rho + m * w_ring
            base = 100 + 3 * lanes * k + 3 * m
            suffix = f"{k + 1}" if lanes == 1 else f"{k + 1}_lane{m + 1}"
            start, end = _ring_pose(radius, angle - alpha), _ring_pose(radius, angle + alpha)
            continuing = chain(start, [(radius * 2.0 * alpha, 1.0 / radius)])
            cont = connecting_road(str(base + 1), f"ring_continue_{suffix}", continuing, jid,
                                   (ring_in.id, "end", lane), (ring_out.id, "start", lane), (w_ring, w_ring), params,
                                   role="ring")
            entry = connecting_road(str(base + 2), f"entry_{suffix}", fillet(arm.end, end), jid,
                                    (arm.id, "end", -1), (ring_out.id, "start", lane), (w_arm, w_ring), params,
                                    role="entry")
            exit_ = connecting_road(str(base + 3), f"exit_{suffix}", fillet(start, arm.end.reversed()), jid,
                                    (ring_in.id, "end", lane), (arm.id, "end", 1), (w_ring, w_arm), params,
                                    role="exit")  # fmt: skip
            connecting += [cont, entry, exit_]
            n = len(connections)
            connections += [
                Connection(str(n + 1), ring_in.id, cont.id, "start", ((lane, -1),)),
                Connection(str(n + 2), arm.id, entry.id, "start", ((-1, -1),)),
                Connection(str(n + 3), ring_in.id, exit_.id, "start", ((lane, -1),)),
            ]
        junctions.append(JunctionSpec(jid, f"roundabout_arm_{k + 1}", tuple(connections)))
    return Scene(name, (*arms, *rings, *connecting), tuple(junctions))
