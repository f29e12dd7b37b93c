"""Roundabout detection: short, round, directed cycles of lanes with roads entering and leaving.

A ring is a directed lane cycle that is
- short: total length between MIN_RING_LENGTH and MAX_RING_LENGTH (a city block can be short too),
- round: it turns one way only and has no long straight parts (a city block has four straight
  sides joined by sharp corners), measured as the share of its length where the turning over a
  window of TURN_WINDOW is below a quarter of the mean curvature 2*pi/L (windows, not samples:
  rings drawn as short straight lanelets turn only where the lanelets meet),
- open to traffic: at least two lanes lead into it and two leave it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from coopcli.geometry.polyline import arc_length, drop_duplicates, wrap_angle
from coopcli.map.network import RoadNetwork

MIN_RING_LENGTH = 30.0  # [m] smaller cycles are mapping artefacts (U-turn loops)
MAX_RING_LENGTH = 300.0  # [m] about 95 m diameter, larger than urban single- and two-lane roundabouts
MAX_STRAIGHT_SHARE = 0.35  # share of the ring length that may be (nearly) straight
MAX_OPPOSITE_TURN = np.deg2rad(20.0)  # [rad] total turning against the ring's direction allowed
LOOP_STEP = 1.0  # [m] the cycle is judged on its centreline resampled at this step
TURN_WINDOW = 10.0  # [m] (at most an eighth of the ring) the turning is measured over windows this long


@dataclass(frozen=True)
class Ring:
    """A detected roundabout ring: its lanes in driving order, centre (2,) [m], mean radius [m]."""

    lane_ids: tuple[str, ...]
    circulating: frozenset[str]  # lanes of every cycle of this roundabout (all ring lanes)
    center: np.ndarray
    radius: float
    length: float
    clockwise: bool


def find_rings(net: RoadNetwork) -> list[Ring]:
    """All roundabout rings of the network, one per group of cycles sharing lanes (outer lane kept)."""
    ids = sorted(net.lanes)
    if not ids:
        return []
    index = {k: i for i, k in enumerate(ids)}
    lengths = np.array([net.lanes[k].length for k in ids])
    rows, cols = [], []
    for k in ids:
        for s in net.lanes[k].successors:
            rows.append(index[k])
            cols.append(index[s])
    n = len(ids)
    # edge a -> b weighs the length of a: the path length up to the start of b
    graph = csr_matrix((lengths[rows] + 1e-6, (rows, cols)), shape=(n, n))
    pred_of: list[list[int]] = [[] for _ in range(n)]
    for a, b in zip(rows, cols):
        pred_of[b].append(a)
    # only lanes that could lie on a short cycle: both ends have links
    candidates = [i for i in range(n) if pred_of[i] and net.lanes[ids[i]].successors and lengths[i] < MAX_RING_LENGTH]
    if not candidates:
        return []
    dist, pred = dijkstra(graph, directed=True, indices=candidates, limit=MAX_RING_LENGTH, return_predecessors=True)
    cycles: dict[frozenset[int], list[int]] = {}
    for row, u in enumerate(candidates):
        best, best_p = np.inf, -1
        for p in pred_of[u]:
            total = dist[row, p] + lengths[p]
            if total < best:
                best, best_p = total, p
        if not (MIN_RING_LENGTH <= best <= MAX_RING_LENGTH):
            continue
        path = [best_p]
        while path[-1] != u:
            path.append(pred[row, path[-1]])
            if path[-1] < 0:
                break
        if path[-1] != u:
            continue
        cycle = path[::-1]
        cycles.setdefault(frozenset(cycle), cycle)
    rings = [r for r in (_ring_of(net, [ids[i] for i in c]) for c in cycles.values()) if r is not None]
    return _one_per_group(rings)


def _loop(net: RoadNetwork, lane_ids: list[str]) -> np.ndarray:
    """The cycle as one closed polyline (m, 2) [m] resampled every LOOP_STEP (the last point is not the
    first again). Pieces under 1 m carry no reliable heading (and some maps misplace them): left out."""
    shape_ids = [k for k in lane_ids if net.lanes[k].length >= 1.0] or lane_ids
    pts = drop_duplicates(np.vstack([net.lanes[k].centerline for k in shape_ids]), tol=1e-3)
    closed = np.vstack([pts, pts[:1]])
    s = arc_length(closed)
    n = max(int(np.ceil(s[-1] / LOOP_STEP)), 8)
    q = np.linspace(0.0, s[-1], n + 1)[:-1]
    return np.column_stack([np.interp(q, s, closed[:, 0]), np.interp(q, s, closed[:, 1])])


def _ring_of(net: RoadNetwork, lane_ids: list[str]) -> Ring | None:
    # Shape from the closed loop, resampled: rings drawn as many short straight lanelets (two-node
    # bounds, as in hand-drawn Lanelet2 maps) turn only at the joints, so the turning is judged over
    # windows of TURN_WINDOW, not per sample.
    loop = _loop(net, lane_ids)
    seg = np.roll(loop, -1, axis=0) - loop
    ds = np.maximum(np.linalg.norm(seg, axis=1), 1e-9)
    h = np.arctan2(seg[:, 1], seg[:, 0])
    dh = wrap_angle(h - np.roll(h, 1))  # turning at each point, from the segment before to the one after
    length = float(np.sum(ds))
    if length < MIN_RING_LENGTH:
        return None
    total_turn = float(np.sum(dh))
    if abs(abs(total_turn) - 2 * np.pi) > np.deg2rad(30):
        return None  # not a simple loop around one centre
    direction = np.sign(total_turn)
    if -direction * np.sum(np.clip(direction * dh, None, 0.0)) > MAX_OPPOSITE_TURN:
        return None
    # turn[i]: turning within the window of TURN_WINDOW starting at point i (circular)
    k = max(int(round(min(TURN_WINDOW, length / 8.0) / (length / len(loop)))), 1)
    c = np.concatenate([[0.0], np.cumsum(np.concatenate([dh, dh[:k]]))])
    turn = c[k : k + len(dh)] - c[: len(dh)]
    window = k * length / len(loop)
    mean_curv = 2 * np.pi / length
    straight = np.abs(turn) / window < 0.25 * mean_curv
    if np.sum(ds[straight]) / length > MAX_STRAIGHT_SHARE:
        return None
    entering = {p for p, lane in net.lanes.items() if p not in lane_ids and set(lane.successors) & set(lane_ids)}
    leaving = {s for k in lane_ids for s in net.lanes[k].successors if s not in lane_ids}
    if len(entering) < 2 or len(leaving) < 2:
        return None
    pts = np.vstack([net.lanes[k].centerline for k in lane_ids])
    center = pts.mean(axis=0)
    radius = float(np.mean(np.linalg.norm(pts - center, axis=1)))
    return Ring(tuple(lane_ids), frozenset(lane_ids), center, radius, length, clockwise=bool(direction < 0))


def _one_per_group(rings: list[Ring]) -> list[Ring]:
    """Rings that share a lane or have centres within half a radius are one roundabout; keep the longest."""
    rings = sorted(rings, key=lambda r: (-r.length, r.lane_ids))
    kept: list[Ring] = []
    for r in rings:
        for i, k in enumerate(kept):
            if r.circulating & k.circulating or np.linalg.norm(r.center - k.center) < 0.5 * k.radius:
                kept[i] = replace(k, circulating=k.circulating | r.circulating)
                break
        else:
            kept.append(r)
    return kept
