"""Choosing the scene in a road network: a junction, a roundabout, or a circle around a point.

Rules without a choice (`select_scene(net)`): a network with exactly one roundabout whose other
junctions all lie within NEARBY_JUNCTIONS of it is that roundabout; a network with exactly one
junction is that junction; a network without junctions whose lanes include one both directions
share is that narrowing; otherwise `MapContentError` lists the junctions to choose from (a
roundabout as one entry `R<k> (roundabout)`, its parts named after it).

With recorded tracks (`TrackSample`, positions in the map's frame) and no explicit choice: the
sites the recorded vehicles pass through. A site's core is its junction lanes' extent (a ring: its
radius plus a lane); a vehicle passes through it with at least CORE_SAMPLES positions there. The
busiest site is the scene; other sites within NEARBY_JUNCTIONS of it that at least VISITED_SHARE as
many vehicles pass join it (one scene around all of them: the recording covers them).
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
CORE_SAMPLES = 2  # positions of one vehicle inside a site's core that make it pass through the site
VISITED_SHARE = 0.25  # [-] a site passed by this share of the busiest site's vehicles is part of the scene too


@dataclass(frozen=True)
class TrackSample:
    """Recorded vehicle positions in the map's frame: xy (n, 2) [m], track (n,) int (one id per vehicle)."""

    xy: np.ndarray
    track: np.ndarray
    source: str = ""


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
    tracks: TrackSample | None = None,
) -> SceneChoice:
    """The scene of `net` by the rules in the module docstring, or as chosen (`junction`, `center`
    and `radius` win over `tracks`)."""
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
        places = scene_sites(net, rings, sites)
        match = [s for s in places + sites if s.id == str(junction)]
        if not match:
            raise MapContentError(f"no junction '{junction}' in the map; junctions: {_site_list(places)}")
        site = match[0]
        if site.kind == "roundabout":
            return _ring_choice(net, rings[int(site.id[1:]) - 1], sites)
        for ring in rings:
            if _on_ring(net, site, ring):
                return _ring_choice(net, ring, sites)
        return _site_choice(net, site.lane_ids, f"junction {site.id}", rings)
    if tracks is not None:
        return _from_tracks(net, rings, sites, tracks)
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
    places = scene_sites(net, rings, sites)
    raise MapContentError(
        f"the map has {len(places)} junctions; choose one with --junction ID, --center X,Y --radius R, or let a "
        f"recording choose with --tracks FILE: {_site_list(places)}"
    )


def scene_sites(net: RoadNetwork, rings: list[Ring], sites: list[Site]) -> list[Site]:
    """The places a scene can be: each ring as one site `R<k>` (kind "roundabout"; its lanes: the
    ring's and those of its parts), then the sites that are no roundabout part."""
    out = []
    for k, ring in enumerate(rings):
        parts = [s for s in sites if s.kind == "roundabout part" and _on_ring(net, s, ring)]
        lanes = frozenset(ring.circulating).union(*(s.lane_ids for s in parts))
        out.append(Site(f"R{k + 1}", np.asarray(ring.center, dtype=float), "roundabout", lanes))
    return out + [s for s in sites if s.kind != "roundabout part"]


def _on_ring(net: RoadNetwork, site: Site, ring: Ring) -> bool:
    return bool(site.lane_ids & ring.circulating) or any(
        s in ring.circulating for l in site.lane_ids for s in net.lanes[l].successors
    )


def _core(net: RoadNetwork, site: Site, rings: list[Ring]) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius [m] of the part of a site vehicles pass through when they use it."""
    if site.kind == "roundabout":
        ring = rings[int(site.id[1:]) - 1]
        width = max(float(np.max(net.lanes[l].width)) for l in ring.circulating)
        return np.asarray(ring.center, dtype=float), ring.radius + width
    center, radius = _extent(net, site.lane_ids)
    return center, max(radius - APPROACH_MARGIN, 5.0)


def _choice_of(net: RoadNetwork, site: Site, rings: list[Ring], sites: list[Site]) -> SceneChoice:
    if site.kind == "roundabout":
        return _ring_choice(net, rings[int(site.id[1:]) - 1], sites)
    return _site_choice(net, site.lane_ids, f"junction {site.id}", rings)


def _from_tracks(net: RoadNetwork, rings: list[Ring], sites: list[Site], tracks: TrackSample) -> SceneChoice:
    """The scene of the sites the recorded vehicles pass through (module docstring)."""
    places = scene_sites(net, rings, sites)
    if not places:
        raise MapContentError("the map has no junction or roundabout for the recorded vehicles to pass through")
    xy = np.asarray(tracks.xy, dtype=float).reshape(-1, 2)
    ids, track = np.unique(np.asarray(tracks.track), return_inverse=True)
    passed = np.zeros(len(places), dtype=int)
    for i, site in enumerate(places):
        c, r = _core(net, site, rings)
        inside = np.linalg.norm(xy - c, axis=1) <= r
        passed[i] = int(np.sum(np.bincount(track[inside], minlength=len(ids)) >= CORE_SAMPLES))
    if passed.max() == 0:
        med = np.median(xy, axis=0) if len(xy) else np.array([np.nan, np.nan])
        raise MapContentError(
            f"none of the {len(ids)} recorded vehicles{f' ({tracks.source})' if tracks.source else ''} passes through a "
            f"junction of the map (they centre at {med[0]:.1f},{med[1]:.1f}; junctions: {_site_list(places)}); are the "
            "recording and the map in one frame? (--offset DX,DY) or choose with --junction ID"
        )
    best = int(np.argmax(passed))  # first in list order on a tie: roundabouts first
    chosen = [
        i for i in range(len(places))
        if passed[i] >= VISITED_SHARE * passed[best]
        and np.linalg.norm(places[i].position - places[best].position) < NEARBY_JUNCTIONS
    ]  # fmt: skip
    if len(chosen) == 1:
        return _choice_of(net, places[best], rings, sites)
    lanes = frozenset().union(*(places[i].lane_ids for i in chosen))
    choice = _site_choice(net, lanes, " + ".join(
        places[i].id if places[i].kind == "roundabout" else f"junction {places[i].id}" for i in chosen), rings)
    through = frozenset().union(*(_choice_of(net, places[i], rings, sites).through_lanes or frozenset() for i in chosen))
    return SceneChoice(choice.center, choice.radius, through, choice.label, choice.rings)


def _site_list(sites: list[Site]) -> str:
    return "; ".join(f"{s.id} ({s.kind}) at {s.position[0]:.1f},{s.position[1]:.1f}" for s in sites)
