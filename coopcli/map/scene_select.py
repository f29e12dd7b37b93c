"""Choosing the scene in a road network: a junction, a roundabout, or a circle around a point.

Rules without a choice (`select_scene(net)`): a network with exactly one roundabout whose other
junctions all lie within NEARBY_JUNCTIONS of it is that roundabout; a network with exactly one
junction is that junction; a network without junctions whose lanes include one both directions
share is that narrowing; otherwise `MapContentError` lists the junctions to choose from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.errors import MapContentError
from coopcli.map.network import RoadNetwork
from coopcli.map.roundabout import Ring, find_rings

DEFAULT_RADIUS = 60.0  # [m] scene radius for --center without --radius
APPROACH_MARGIN = 25.0  # [m] added around a junction or ring so approaches are inside the scene
NEARBY_JUNCTIONS = 200.0  # [m] junctions this close to a roundabout belong to its surroundings (a drone site is ~200-400 m wide)
SITE_LINKAGE = 25.0  # [m] branch points closer than this form one junction site (maps without junctions)


@dataclass(frozen=True)
class Site:
    """A place a user can choose as the scene: id, position (2,) [m], kind, lanes it consists of."""

    id: str
    position: np.ndarray
    kind: str
    lane_ids: frozenset[str]


@dataclass(frozen=True)
class SceneChoice:
    """The chosen scene: border circle, lanes every route must use (None: any), rings inside."""

    center: np.ndarray
    radius: float
    through_lanes: frozenset[str] | None
    label: str
    rings: tuple[Ring, ...]


def junction_sites(net: RoadNetwork, rings: list[Ring] | None = None) -> list[Site]:
    """The network's junctions (OpenDRIVE) or, without any, clusters of lane branch points; kind
    "roundabout part", "signalized junction" or "junction"."""
    rings = find_rings(net) if rings is None else rings
    circulating = set().union(*(r.circulating for r in rings)) if rings else set()
    # where traffic lights stand: the ends of the lanes they control
    lit = np.array([net.lanes[k].centerline[-1] for k in net.traffic_lights if k in net.lanes]).reshape(-1, 2)
    sites = []
    if net.junctions:
        for j in net.junctions.values():
            lanes = [l for l in j.lane_ids if l in net.lanes]
            if not lanes:
                continue
            pts = np.vstack([net.lanes[l].centerline for l in lanes])
            touches_ring = any(s in circulating or l in circulating for l in lanes for s in net.lanes[l].successors)
            sites.append(Site(j.id, pts.mean(axis=0), _kind(net, lanes, touches_ring, lit), frozenset(lanes)))
        return sites
    preds = net.predecessors()
    points, owners = [], []
    for lane in net.lanes.values():
        if len(lane.successors) >= 2:
            points.append(lane.centerline[-1])
            owners.append({lane.id, *lane.successors})
        if len(preds[lane.id]) >= 2:
            points.append(lane.centerline[0])
            owners.append({lane.id, *preds[lane.id]})
    if not points:
        return []
    pts = np.asarray(points)
    label = -np.ones(len(pts), dtype=int)
    n_clusters = 0
    for i in range(len(pts)):
        if label[i] >= 0:
            continue
        label[i] = n_clusters
        stack = [i]
        while stack:
            k = stack.pop()
            near = np.flatnonzero((np.linalg.norm(pts - pts[k], axis=1) < SITE_LINKAGE) & (label < 0))
            label[near] = n_clusters
            stack.extend(near.tolist())
        n_clusters += 1
    order = sorted(range(n_clusters), key=lambda c: tuple(np.round(pts[label == c].mean(axis=0), 1)))
    for k, c in enumerate(order):
        lanes = frozenset().union(*(owners[i] for i in np.flatnonzero(label == c)))
        touches_ring = bool(lanes & circulating)
        sites.append(Site(f"c{k + 1}", pts[label == c].mean(axis=0), _kind(net, lanes, touches_ring, lit), lanes))
    return sites


def _kind(net: RoadNetwork, lanes, touches_ring: bool, lit: np.ndarray) -> str:
    """"roundabout part", "signalized junction" (a traffic light, `lit` (k, 2) [m], stands within
    the scene the site would give) or "junction"."""
    if touches_ring:
        return "roundabout part"
    if len(lit):
        center, radius = _extent(net, lanes)
        if np.any(np.linalg.norm(lit - center, axis=1) <= radius):
            return "signalized junction"
    return "junction"


def _extent(net: RoadNetwork, lanes) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius [m] of the scene around a site's lanes (with approaches)."""
    pts = np.vstack([net.lanes[l].centerline for l in lanes])
    center = (pts.min(axis=0) + pts.max(axis=0)) / 2
    return center, float(np.max(np.linalg.norm(pts - center, axis=1))) + APPROACH_MARGIN


def _site_choice(net: RoadNetwork, lanes: frozenset[str], label: str, rings: list[Ring]) -> SceneChoice:
    center, radius = _extent(net, lanes)
    inside = tuple(r for r in rings if np.linalg.norm(r.center - center) < radius)
    return SceneChoice(center, radius, lanes, label, inside)


def _ring_choice(net: RoadNetwork, ring: Ring, sites: list[Site]) -> SceneChoice:
    lanes = set(ring.circulating)
    for s in sites:
        if s.kind == "roundabout part":
            lanes |= s.lane_ids
    width = max(float(np.max(net.lanes[l].width)) for l in ring.circulating)
    return SceneChoice(ring.center, ring.radius + width + APPROACH_MARGIN, frozenset(ring.circulating), "roundabout", (ring,))


def select_scene(
    net: RoadNetwork,
    *,
    junction: str | None = None,
    center: tuple[float, float] | None = None,
    radius: float | None = None,
) -> SceneChoice:
    """The scene of `net` by the rules in the module docstring, or as chosen."""
    if not net.lanes:
        raise MapContentError("the map has no drivable lanes: nothing to import")
    rings = find_rings(net)
    if center is not None:
        c = np.asarray(center, dtype=float)
        r = DEFAULT_RADIUS if radius is None else float(radius)
        if r <= 0:
            raise MapContentError(f"--radius must be positive, got {r}")
        all_pts = np.vstack([l.centerline for l in net.lanes.values()])
        if np.min(np.linalg.norm(all_pts - c, axis=1)) > r:
            raise MapContentError(f"no lane within {r:.0f} m of --center {c[0]:.1f},{c[1]:.1f}")
        inside = tuple(g for g in rings if np.linalg.norm(g.center - c) + g.radius < r)
        return SceneChoice(c, r, None, f"circle at {c[0]:.1f},{c[1]:.1f}", inside)
    sites = junction_sites(net, rings)
    if junction is not None:
        match = [s for s in sites if s.id == str(junction)]
        if not match:
            raise MapContentError(f"no junction '{junction}' in the map; junctions: {_site_list(sites)}")
        site = match[0]
        for ring in rings:
            if site.lane_ids & ring.circulating or any(
                s in ring.circulating for l in site.lane_ids for s in net.lanes[l].successors
            ):
                return _ring_choice(net, ring, sites)
        return _site_choice(net, site.lane_ids, f"junction {site.id}", rings)
    if len(rings) == 1:
        ring = rings[0]
        others = [s for s in sites if s.kind != "roundabout part"]
        if all(np.linalg.norm(s.position - ring.center) < NEARBY_JUNCTIONS for s in others):
            return _ring_choice(net, ring, sites)
    if len(sites) == 1:
        return _site_choice(net, sites[0].lane_ids, f"junction {sites[0].id}", rings)
    shared = frozenset(k for k, lane in net.lanes.items() if lane.opposite_of is not None)
    if not sites and shared:
        return _site_choice(net, shared, "narrowing", rings)
    if not sites:
        raise MapContentError(
            f"the map has no junction and no branching lanes ({len(net.lanes)} lanes that only continue each other); "
            "choose a scene with --center X,Y --radius R"
        )
    raise MapContentError(
        f"the map has {len(sites)} junctions; choose one with --junction ID or --center X,Y --radius R: {_site_list(sites)}"
    )


def _site_list(sites: list[Site]) -> str:
    return "; ".join(f"{s.id} ({s.kind}) at {s.position[0]:.1f},{s.position[1]:.1f}" for s in sites)
