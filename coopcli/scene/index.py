"""Per-map arrays the predictor needs, computed once per ScenarioMap.

R routes, Z zones. Route geometry on a uniform grid of `ds` metres padded to M samples (so a
batch of (route, s) lookups is one gather); per route its zones sorted by stop line, padded to
Zr; per route pair the zones where they conflict (padded to Kp); per route pair the part of
one route that the other drives too (same lane ahead, or a shared downstream lane after a merge; a pair
may share several stretches at different offsets).

Conflict: two routes conflict in a zone when both pass it and they start at different entries
(routes of the same entry never conflict, see ConflictZone). prio[z, a, b]: route a has right
of way over route b in zone z (from the map's priority pairs; a pair without a rule has none).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from scipy.spatial import cKDTree

from coopcli.compiled import njit
from coopcli.geometry.polyline import project, wrap_angle
from coopcli.map.scenario import ScenarioMap

T = TypeVar("T")

HOLD_CLEARANCE = 6.0  # [m] car length plus stop margin: a zone line closer than this behind the previous
# zone's target line is held at the previous zone's stop line
NO_ZONE = 1e9  # [m] nz_stop / nz_target where no zone is ahead (finite, so products with masks stay finite)
SHARED_SEPARATION = 2.5  # [m] centrelines closer than this count as one lane for car following
SHARED_LATERAL = 1.0  # [m] a centreline point this close to another route's centreline is on its lane...
SHARED_HEADING = 0.5  # [rad] ...if the headings differ by less than this (else it crosses it)
SHARED_MIN = 2.0  # [m] shorter common runs are crossings, not a shared lane
HEADING_LOOKAHEAD = 100.0
GRID_PAD = 32  # grid samples appended to every row, so that index + (front offset) stays in the row
COLLISION_DS = 0.25  # [m] step of the nearest-sample pose grid of the collision check
COLLISION_EXTEND = 200.0  # [m] the collision grid runs on straight this far past each route's end  # [m] window of the "max heading change ahead" feature (DESIGN.md)


@dataclass(frozen=True)
class SceneIndex:
    """Arrays (shapes in brackets):

    ds: grid step [m]. length (R,) [m]. grid_xy (R, M, 2) [m], grid_heading (R, M) [rad, unwrapped],
    grid_vmax (R, M) [m/s], grid_dheading (R, M) [rad] max |heading change| over the next 100 m.
    entry (R,) int: entry gate index of each route.
    rz_zone (R, Zr) int, rz_stop / rz_target (R, Zr) [m], rz_valid (R, Zr): each route's zones by s_stop.
    conflict (Z, R, R) bool, prio (Z, R, R) bool.
    rp_zone (R, R, Kp) int, rp_stop_a / rp_target_a / rp_stop_b / rp_target_b (R, R, Kp) [m],
    rp_prio_ab / rp_prio_ba (R, R, Kp) bool, rp_valid (R, R, Kp): zones where route a conflicts
    with route b, sorted by zone index (so [a, b, k] and [b, a, k] name the same zone).
    rp_hold_a (R, R, Kp) [m]: where a vehicle on a that must not enter the zone halts: the zone's
    stop line, or the stop line of the zone before it when halting at this one would leave a car
    standing inside that one (chains of adjacent zones: "don't block the box").
    sh_valid (R, R, S) bool, sh_lo / sh_hi (R, R, S) [m], sh_off (R, R, S) [m]: the S stretches where
    route b runs on route a's path (a pair has up to S, each at its own offset; slot 0 the longest):
    a vehicle on b at s_b with sh_lo[a, b, k] <= s_b <= sh_hi[a, b, k] is on a's path at
    s_a = s_b + sh_off[a, b, k]. Routes of one entry share exactly one stretch, their common start
    (slot 0): route choice and perception read only that one.
    nz_stop / nz_target / nz_valid (R, M): for a front bumper at grid sample m of the route, the
    stop and target line of the next zone (the first whose target line is ahead) and whether there is one.
    zone_ids (Z,), route_ids (R,). s_exit (R,) [m]: each route's exit border.
    """

    ds: float
    length: np.ndarray
    grid_xy: np.ndarray
    grid_heading: np.ndarray
    grid_vmax: np.ndarray
    grid_dheading: np.ndarray
    entry: np.ndarray
    rz_zone: np.ndarray
    rz_stop: np.ndarray
    rz_target: np.ndarray
    rz_valid: np.ndarray
    conflict: np.ndarray
    prio: np.ndarray
    rp_zone: np.ndarray
    rp_stop_a: np.ndarray
    rp_target_a: np.ndarray
    rp_hold_a: np.ndarray
    rp_stop_b: np.ndarray
    rp_target_b: np.ndarray
    rp_prio_ab: np.ndarray
    rp_prio_ba: np.ndarray
    rp_valid: np.ndarray
    sh_valid: np.ndarray
    sh_lo: np.ndarray
    sh_hi: np.ndarray
    sh_off: np.ndarray
    nz_stop: np.ndarray
    nz_target: np.ndarray
    nz_valid: np.ndarray
    zone_ids: tuple[str, ...]
    route_ids: tuple[str, ...]
    s_exit: np.ndarray | None = None  # (R,) [m] where each route leaves the scene (its exit border)

    @property
    def grid_vmax32(self) -> np.ndarray:
        """grid_vmax as float32 (the rollout's dtype), cached."""
        return self.derived("_vmax32", lambda: self.grid_vmax.astype(np.float32))

    @property
    def n_routes(self) -> int:
        return len(self.route_ids)

    @property
    def n_zones(self) -> int:
        return len(self.zone_ids)

    def grid_index(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower grid index (int) and fraction in [0, 1] of arc lengths s (clamped to the grid)."""
        m = self.grid_xy.shape[1]
        x = np.clip(s / self.ds, 0.0, m - 1.000001)
        i0 = x.astype(np.intp)
        return i0, x - i0

    def derived(self, name: str, build: Callable[[], T]) -> T:
        """A value that depends on this (frozen) index only: built by build() on first use and kept
        on the index under name (the map tables, the step's tables, ...); read-only use."""
        hit = self.__dict__.get(name)
        if hit is None:
            hit = build()
            object.__setattr__(self, name, hit)
        return hit

    def collision_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading (R, Mc) float32 on a COLLISION_DS grid (cached), extended straight beyond
        each route's end by COLLISION_EXTEND."""
        return self.derived("_cgrid", self._collision_grid)

    def collision_trig(self) -> tuple[np.ndarray, np.ndarray]:
        """cos, sin (R, Mc) float32 of the collision grid's heading (cached): numpy's, element by element
        what numpy gives for the headings of any gather of cells (so a compiled kernel reads them)."""
        return self.derived("_ctrig", lambda: (np.cos(self.collision_grid()[2]), np.sin(self.collision_grid()[2])))

    def _collision_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n_r, m = self.grid_heading.shape
        mc = int(np.ceil((self.length.max() + COLLISION_EXTEND) / COLLISION_DS)) + 1
        sg = np.broadcast_to(np.arange(mc) * COLLISION_DS, (n_r, mc))
        x, y, h = self.pose_xyh(np.arange(n_r)[:, None], sg)
        return x.astype(np.float32), y.astype(np.float32), h.astype(np.float32)

    def pose_nearest(self, route: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading (float32) at the nearest COLLISION_DS sample of (route, s): within
        COLLISION_DS / 2 of the exact pose along the route. For the batched collision check.
        route (N, 1) int with s (N, L) float: one compiled pass (`_nearest_poses`); other shapes
        (broadcast): `pose_nearest_numpy`, the reference."""
        s = np.asarray(s)
        route = np.asarray(route)
        if s.ndim == 2 and route.shape == (s.shape[0], 1) and s.dtype in (np.float32, np.float64):
            scale, half = s.dtype.type(1.0 / COLLISION_DS), s.dtype.type(0.5)  # numpy's arithmetic: in s's dtype
            return _nearest_poses(*self.collision_grid(), np.ascontiguousarray(route[:, 0], dtype=np.intp), s, scale,
                                  half)
        return self.pose_nearest_numpy(route, s)

    def pose_nearest_numpy(self, route: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`pose_nearest` as array expressions over broadcast shapes (the reference)."""
        x, y, h = self.collision_grid()
        mc = x.shape[1]
        i = (np.asarray(s) * (1.0 / COLLISION_DS) + 0.5).astype(np.intp)
        np.minimum(i, mc - 1, out=i)
        i += np.asarray(route) * mc
        return x.take(i), y.take(i), h.take(i)

    def pose(self, route: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centre position (..., 2) [m] and heading (...) [rad] at (route, s), broadcast shapes."""
        x, y, h = self.pose_xyh(route, s)
        return np.stack([x, y], axis=-1), h

    def pose_xyh(self, route: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y [m] and heading [rad] at (route, s) as three arrays of the broadcast shape
        (linear interpolation on the grid; beyond the route's end the last piece goes on straight)."""
        route = np.broadcast_to(route, np.shape(s))
        s_in = np.minimum(s, self.length[route])
        i0, f = self.grid_index(s_in)
        m = self.grid_xy.shape[1]
        flat = route * m + i0
        gx, gy = self.grid_xy[..., 0].ravel(), self.grid_xy[..., 1].ravel()
        gh = self.grid_heading.ravel()
        x0, y0, h0 = gx.take(flat), gy.take(flat), gh.take(flat)
        flat += 1
        x = x0 + (gx.take(flat) - x0) * f
        y = y0 + (gy.take(flat) - y0) * f
        h = h0 + (gh.take(flat) - h0) * f
        beyond = s - s_in
        if np.any(beyond > 0):
            x += beyond * np.cos(h)
            y += beyond * np.sin(h)
        return x, y, h

    def grid_pos(self, s: np.ndarray) -> np.ndarray:
        """Nearest grid sample index (int, clamped) of arc lengths s [m]."""
        i = (s * (1.0 / self.ds) + 0.5).astype(np.intp)  # s >= 0: truncation is rounding here
        return np.minimum(i, self.grid_xy.shape[1] - 1 - GRID_PAD, out=i)

    def at(self, table: np.ndarray, route: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Nearest-sample lookup of a (R, M) grid table at (route, s)."""
        m = table.shape[1]
        i = np.clip(np.rint(s / self.ds), 0, m - 1).astype(np.intp)
        return table[route, i]

    def next_stop(self, route: np.ndarray, front: np.ndarray) -> np.ndarray:
        """(N,) [m] the stop line of the next zone of each vehicle on route (N,) int with its front at
        front (N,) [m]: the first zone of its route whose target line is ahead of the front (inf: none).
        Compiled (`next_stop_numpy`: the reference)."""
        return _next_stop(self.rz_valid, self.rz_stop, self.rz_target, np.ascontiguousarray(route, dtype=np.intp),
                          np.asarray(front, dtype=np.float64))

    def next_stop_numpy(self, route: np.ndarray, front: np.ndarray) -> np.ndarray:
        """`next_stop` as array expressions (the reference)."""
        ahead = self.rz_valid[route] & (self.rz_target[route] > front[:, None])
        return np.where(ahead, self.rz_stop[route], np.inf).min(axis=1)

    def queues(self, route: np.ndarray, s: np.ndarray, hl: np.ndarray, stop: np.ndarray,
               valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """n_lead, n_foll (N,) int: per vehicle i the other valid vehicles j on its path (`on_path`,
        any stretch) ahead of it whose rear is before stop[i] [m] (a line in i's frame), and those
        behind it. route (N,) int, s, hl (N,) [m] centres and half lengths, valid (N,) bool.
        Compiled (`queues_numpy`: the reference)."""
        return _queues(self.sh_valid, self.sh_lo, self.sh_hi, self.sh_off, np.ascontiguousarray(route, dtype=np.intp),
                       np.asarray(s, dtype=np.float64), np.asarray(hl, dtype=np.float64),
                       np.asarray(stop, dtype=np.float64), np.asarray(valid, dtype=np.bool_))

    def queues_numpy(self, route: np.ndarray, s: np.ndarray, hl: np.ndarray, stop: np.ndarray,
                     valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`queues` as array expressions (the reference)."""
        # on[i, j, k]: vehicle j is on i's path in stretch k, at p[i, j, k] in i's arc length
        on, p = self.on_path(route[:, None], route[None, :], s[None, :])
        on &= (valid[:, None] & valid[None, :] & ~np.eye(len(s), dtype=bool))[..., None]
        si, stop_i, hl_j = s[:, None, None], stop[:, None, None], hl[None, :, None]
        n_lead = np.sum(np.any(on & (p > si) & (p - hl_j < stop_i), axis=-1), axis=1)
        n_foll = np.sum(np.any(on & (p < si), axis=-1), axis=1)
        return n_lead, n_foll

    def on_path(self, ra: np.ndarray, rb: np.ndarray, s_b: np.ndarray,
                margin: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """`on_shared` for vehicles on routes rb at s_b [m] seen from routes ra (broadcast together)."""
        return on_shared(self.sh_valid[ra, rb], self.sh_lo[ra, rb], self.sh_hi[ra, rb], self.sh_off[ra, rb], s_b, margin)


@njit(cache=True)
def _nearest_poses(gx: np.ndarray, gy: np.ndarray, gh: np.ndarray, route: np.ndarray, s: np.ndarray, scale, half):
    """`SceneIndex.pose_nearest` of route (N,) and s (N, L) on the collision grid gx, gy, gh (R, Mc):
    the sample int(s * scale + half) in the dtype of s (scale, half of it), at most the last one, read
    from the flat grid as numpy's take does (a negative index counts from the end)."""
    n, n_l = s.shape
    mc = gx.shape[1]
    fx, fy, fh = gx.ravel(), gy.ravel(), gh.ravel()
    x, y, h = np.empty((n, n_l), dtype=gx.dtype), np.empty((n, n_l), dtype=gy.dtype), np.empty((n, n_l), dtype=gh.dtype)
    for i in range(n):
        r0 = route[i] * mc
        for k in range(n_l):
            f = min(int(s[i, k] * scale + half), mc - 1) + r0
            x[i, k], y[i, k], h[i, k] = fx[f], fy[f], fh[f]
    return x, y, h


@njit(cache=True)
def _next_stop(rz_valid, rz_stop, rz_target, route, front):
    out = np.full(len(route), np.inf)
    for i in range(len(route)):
        r = route[i]
        for k in range(rz_valid.shape[1]):
            if rz_valid[r, k] and rz_target[r, k] > front[i] and rz_stop[r, k] < out[i]:
                out[i] = rz_stop[r, k]
    return out


@njit(cache=True)
def _queues(sh_valid, sh_lo, sh_hi, sh_off, route, s, hl, stop, valid):
    n, n_s = len(route), sh_valid.shape[2]
    n_lead, n_foll = np.zeros(n, dtype=np.intp), np.zeros(n, dtype=np.intp)
    for i in range(n):
        if not valid[i]:
            continue
        for j in range(n):
            if j == i or not valid[j]:
                continue
            lead = foll = False
            a, b = route[i], route[j]
            for k in range(n_s):
                # j on i's path in stretch k at p in i's frame
                on, p = on_stretch(sh_valid[a, b, k], sh_lo[a, b, k], sh_hi[a, b, k], sh_off[a, b, k], s[j], 0.0)
                if on:
                    lead = lead or (p > s[i] and p - hl[j] < stop[i])
                    foll = foll or p < s[i]
            if lead:
                n_lead[i] += 1
            if foll:
                n_foll[i] += 1
    return n_lead, n_foll


@njit(cache=True, inline="always")
def on_stretch(valid: bool, lo: float, hi: float, off: float, s_b: float, margin: float) -> tuple[bool, float]:
    """`on_shared` of one vehicle and one stretch, for compiled loops (the same comparisons and sum)."""
    return valid and lo - margin <= s_b and s_b <= hi + margin, s_b + off


def on_shared(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, off: np.ndarray, s_b: np.ndarray,
              margin: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Where a vehicle on route b at s_b [m] (...) is on route a's path: on (..., S) it lies in the
    pair's stretch k (its bounds widened by margin [m], e.g. its half length), pos (..., S) [m] its
    position in a's frame. valid, lo, hi, off (..., S): the pair's `SceneIndex.sh_*` rows. The one
    place a position is carried into another route's frame; compiled loops take it one stretch at a
    time from `on_stretch` (the spawn gap test `simulation.scenario_sampling.gap_ok`, the urgency
    queues `SceneIndex.queues`, `interactions.assumed_routes`; each checked against its numpy form
    over this function). The step's compiled leader search reads the same tables, its bounds per
    neighbour built once (`scene.world.vehicle_params`)."""
    s = np.asarray(s_b, dtype=np.float64)[..., None]
    mg = np.asarray(margin, dtype=np.float64)[..., None]
    return valid & (lo - mg <= s) & (s <= hi + mg), s + off


def build_scene_index(m: ScenarioMap, ds: float = 0.5) -> SceneIndex:
    """Precompute the arrays of a scenario map (pure; a few ms for a typical map)."""
    if not ds > 0:
        raise ValueError(f"ds must be > 0, got {ds}")
    routes = m.routes
    n_r = len(routes)
    rid = m.route_index()
    length = np.array([r.length for r in routes])
    n_m = int(np.ceil(length.max() / ds)) + 2 + GRID_PAD
    grid_xy = np.zeros((n_r, n_m, 2))
    grid_h = np.zeros((n_r, n_m))
    grid_v = np.zeros((n_r, n_m))
    grid_dh = np.zeros((n_r, n_m))
    for k, r in enumerate(routes):
        sg = np.minimum(np.arange(n_m) * ds, r.length)
        grid_xy[k, :, 0] = np.interp(sg, r.s, r.centerline[:, 0])
        grid_xy[k, :, 1] = np.interp(sg, r.s, r.centerline[:, 1])
        h = np.unwrap(r.heading)
        grid_h[k] = np.interp(sg, r.s, h)
        grid_v[k] = np.interp(sg, r.s, r.speed_limit)
        grid_dh[k] = _max_change_ahead(grid_h[k], int(round(HEADING_LOOKAHEAD / ds)))
    entries = {g: i for i, g in enumerate(sorted({r.entry_id for r in routes}))}
    entry = np.array([entries[r.entry_id] for r in routes])

    zones = m.conflict_zones
    n_z = len(zones)
    per_route: list[list[tuple[float, float, int]]] = [[] for _ in routes]
    conflict = np.zeros((n_z, n_r, n_r), dtype=bool)
    prio = np.zeros((n_z, n_r, n_r), dtype=bool)
    prio_pad = np.zeros((max(n_z, 1), n_r, n_r), dtype=bool)
    stop = np.full((max(n_z, 1), n_r), np.nan)  # one dummy row when there is no zone
    target = np.full((max(n_z, 1), n_r), np.nan)
    sh_valid, sh_lo, sh_hi, sh_off, sh_core = _shared_paths(m)
    for z, zone in enumerate(zones):
        ids = [rid[zr.route_id] for zr in zone.routes]
        for zr, r in zip(zone.routes, ids):
            per_route[r].append((zr.s_stop, zr.s_target, z))
            stop[z, r], target[z, r] = zr.s_stop, zr.s_target
        for p in zone.priority:
            prio[z, rid[p.high], rid[p.low]] = True
        for a in ids:
            for b in ids:
                if zone.priority:  # the map lists a pair for every conflicting route pair
                    c = prio[z, a, b] or prio[z, b, a]
                else:
                    c = entry[a] != entry[b]
                # b drives a's lane through the whole zone: follower/leader, not a conflict
                through = np.any(sh_valid[a, b] & (sh_core[a, b, :, 0] <= stop[z, b]) & (target[z, b] <= sh_core[a, b, :, 1]))
                conflict[z, a, b] = c and a != b and not through
    conflict &= conflict.transpose(0, 2, 1)
    n_zr = max([len(x) for x in per_route] + [1])
    rz_zone = np.zeros((n_r, n_zr), dtype=np.intp)
    rz_stop = np.zeros((n_r, n_zr))
    rz_target = np.zeros((n_r, n_zr))
    rz_valid = np.zeros((n_r, n_zr), dtype=bool)
    hold = np.full((max(n_z, 1), n_r), np.nan)
    for r, lst in enumerate(per_route):
        for k, (a, b, z) in enumerate(sorted(lst)):
            rz_zone[r, k], rz_stop[r, k], rz_target[r, k], rz_valid[r, k] = z, a, b, True
            # don't block the box: a car halted before this line would stand in the previous zone
            if k and a - HOLD_CLEARANCE < rz_target[r, k - 1]:
                hold[z, r] = hold[rz_zone[r, k - 1], r]
            else:
                hold[z, r] = a

    # rp_*[a, b, k]: the k-th zone (by index) where routes a and b conflict
    counts = conflict.sum(axis=0)
    n_kp = max(int(counts.max()) if n_z else 0, 1)
    rp_zone = np.zeros((n_r, n_r, n_kp), dtype=np.intp)
    rp_valid = np.zeros((n_r, n_r, n_kp), dtype=bool)
    for a in range(n_r):
        for b in range(n_r):
            zs = np.nonzero(conflict[:, a, b])[0]
            rp_zone[a, b, : len(zs)] = zs
            rp_valid[a, b, : len(zs)] = True
    ra = np.arange(n_r)[:, None, None]
    rb = np.arange(n_r)[None, :, None]
    rp_stop_a = np.where(rp_valid, stop[rp_zone, ra], 0.0)
    rp_target_a = np.where(rp_valid, target[rp_zone, ra], 0.0)
    rp_hold_a = np.where(rp_valid, hold[rp_zone, ra], 0.0)
    rp_stop_b = np.where(rp_valid, stop[rp_zone, rb], 0.0)
    rp_target_b = np.where(rp_valid, target[rp_zone, rb], 0.0)
    prio_pad[:n_z] = prio
    rp_prio_ab = rp_valid & prio_pad[rp_zone, ra, rb]
    rp_prio_ba = rp_valid & prio_pad[rp_zone, rb, ra]

    # nz_*[r, m]: next zone ahead of a front bumper at s = m * ds
    sg = np.arange(n_m) * ds
    ahead = rz_valid[:, None, :] & (rz_target[:, None, :] > sg[None, :, None])
    first = np.argmax(ahead, axis=-1)
    nz_valid = np.take_along_axis(ahead, first[..., None], axis=-1)[..., 0]
    nz_stop = np.where(nz_valid, np.take_along_axis(rz_stop, first, axis=1), NO_ZONE).astype(np.float32)
    nz_target = np.where(nz_valid, np.take_along_axis(rz_target, first, axis=1), NO_ZONE).astype(np.float32)
    return SceneIndex(
        ds=ds, length=length, grid_xy=grid_xy, grid_heading=grid_h, grid_vmax=grid_v, grid_dheading=grid_dh,
        entry=entry, rz_zone=rz_zone, rz_stop=rz_stop, rz_target=rz_target, rz_valid=rz_valid,
        conflict=conflict, prio=prio, rp_zone=rp_zone, rp_stop_a=rp_stop_a, rp_target_a=rp_target_a,
        rp_hold_a=rp_hold_a, rp_stop_b=rp_stop_b, rp_target_b=rp_target_b, rp_prio_ab=rp_prio_ab, rp_prio_ba=rp_prio_ba,
        rp_valid=rp_valid, sh_valid=sh_valid, sh_lo=sh_lo, sh_hi=sh_hi, sh_off=sh_off,
        nz_stop=nz_stop, nz_target=nz_target, nz_valid=nz_valid,
        zone_ids=tuple(z.id for z in zones), route_ids=tuple(r.id for r in routes),
        s_exit=np.array([r.s_exit for r in routes], dtype=np.float64),
    )


def _max_change_ahead(h: np.ndarray, w: int) -> np.ndarray:
    """max over s' in [s, s + w samples] of |h(s') - h(s)| for an unwrapped heading h (M,)."""
    pad = np.concatenate([h, np.full(w, h[-1])])
    win = np.lib.stride_tricks.sliding_window_view(pad, w + 1)[: len(h)]
    return np.maximum(win.max(axis=1) - h, h - win.min(axis=1))


def _shared_paths(m: ScenarioMap) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each route pair (a, b) the stretches of b that run on a's path, each at its own offset
    (returns valid, lo, hi, off (R, R, S) and core (R, R, S, 2): each stretch before `_widen`).

    Common lanes: per lane, b's arc-length range on it and the offset s_a - s_b found by projecting
    the middle of b's range onto a; lanes with the same offset (within 0.5 m) form one stretch. Common
    geometry on other lanes (the connecting roads of one junction overlap, as on roundabouts):
    runs of b's centreline within SHARED_LATERAL of a's, heading alike, at a steady offset, at least
    SHARED_MIN long, that no lane stretch at that offset covers. Two stretches of one pair differ in
    offset: a U-turn round a ring shares the ring with another route twice. Slot 0 is the longest
    lane stretch (or the longest run where no lane is common). A route shares all of itself with
    itself at offset 0.
    """
    routes = m.routes
    n = len(routes)
    ranges = []
    for r in routes:
        d = {}
        for k, lane in enumerate(r.lane_ids):
            sel = r.s[r.lane_index == k]
            if len(sel):
                d[lane] = (float(sel.min()), float(sel.max()))
        ranges.append(d)
    trees = [cKDTree(r.centerline) for r in routes]
    found: dict[tuple[int, int], list[tuple[float, float, float, float, float]]] = {}
    for a, ra in enumerate(routes):
        for b, rb in enumerate(routes):
            if a == b:
                found[a, b] = [(0.0, 0.0, ra.length, 0.0, ra.length)]
                continue
            groups = _lane_groups(ra, rb, ranges[a], ranges[b])
            stretches = [(o, *_widen(ra, rb, l0, l1), l0, l1) for o, l0, l1 in groups]
            for o, l0, l1 in _geometric_runs(ra, rb, trees[a]):
                if not any(abs(o - x[0]) < 0.5 and l0 <= x[2] and x[1] <= l1 for x in stretches):
                    stretches.append((o, *_widen(ra, rb, l0, l1), l0, l1))
            if stretches:
                found[a, b] = stretches
    n_s = max(len(x) for x in found.values())
    valid = np.zeros((n, n, n_s), dtype=bool)
    lo = np.zeros((n, n, n_s))
    hi = np.zeros((n, n, n_s))
    off = np.zeros((n, n, n_s))
    core = np.zeros((n, n, n_s, 2))
    for (a, b), stretches in found.items():
        for k, (o, w0, w1, l0, l1) in enumerate(stretches):
            valid[a, b, k], off[a, b, k], lo[a, b, k], hi[a, b, k] = True, o, w0, w1
            core[a, b, k] = l0, l1
    return valid, lo, hi, off, core


def _lane_groups(ra, rb, ranges_a: dict, ranges_b: dict) -> list[tuple[float, float, float]]:
    """b's stretches on lanes it has in common with a: (offset, lo_b, hi_b), longest first."""
    groups: list[list[float]] = []  # [offset, lo_b, hi_b, total length]
    for lane in sorted(set(ranges_a) & set(ranges_b)):  # sorted: set order of str ids varies between processes
        b0, b1 = ranges_b[lane]
        a0, a1 = ranges_a[lane]
        mid = np.interp(0.5 * (b0 + b1), rb.s, np.arange(len(rb.s)))
        p = rb.centerline[int(round(mid))][None]
        sa, lat = project(ra.centerline, ra.s, p)
        if abs(lat[0]) > 1.0:
            continue
        o = float(sa[0] - rb.s[int(round(mid))])
        l0, l1 = max(b0, a0 - o), min(b1, a1 - o)
        if l1 <= l0:
            continue
        for g in groups:
            if abs(g[0] - o) < 0.5:
                g[1], g[2], g[3] = min(g[1], l0), max(g[2], l1), g[3] + (l1 - l0)
                break
        else:
            groups.append([o, l0, l1, l1 - l0])
    groups.sort(key=lambda g: -g[3])  # stable: of equally long stretches the first lane's first
    return [(g[0], g[1], g[2]) for g in groups]


def _geometric_runs(ra, rb, tree_a: cKDTree) -> list[tuple[float, float, float]]:
    """Runs of b's centreline points that lie on a's path: (offset, lo_b, hi_b), longest first. A point
    is on it within SHARED_LATERAL of a's nearest centreline point with the heading within
    SHARED_HEADING; a run ends where the offset jumps by more than 0.5 m; its offset is that of its
    middle point projected onto a."""
    d, k = tree_a.query(rb.centerline, distance_upper_bound=SHARED_LATERAL)
    near = np.isfinite(d)
    if not near.any():
        return []
    kk = np.where(near, k, 0)
    dh = np.abs(wrap_angle(ra.heading[kk] - rb.heading))
    on = near & (dh < SHARED_HEADING)
    o = ra.s[kk] - rb.s
    cut = np.ones(len(on), dtype=bool)  # cut[i]: a run cannot go on from point i - 1 to point i
    cut[1:] = ~on[:-1] | (np.abs(np.diff(o)) > 0.5)
    runs = []
    starts = np.nonzero(on & cut)[0]
    for i0 in starts:
        i1 = i0
        while i1 + 1 < len(on) and on[i1 + 1] and not cut[i1 + 1]:
            i1 += 1
        if rb.s[i1] - rb.s[i0] >= SHARED_MIN:
            mid = (i0 + i1) // 2
            sa, _ = project(ra.centerline, ra.s, rb.centerline[mid][None])
            runs.append((float(sa[0] - rb.s[mid]), float(rb.s[i0]), float(rb.s[i1])))
    runs.sort(key=lambda r: r[1] - r[2])
    return runs


def _widen(ra, rb, lo: float, hi: float) -> tuple[float, float]:
    """Extend b's stretch [lo, hi] on a's path while b's centreline stays within SHARED_SEPARATION
    of a's (where two routes fan out at a diverge or come together at a merge, two cars on them
    still touch, so they keep following each other)."""
    n = len(rb.s)
    i_lo = int(np.searchsorted(rb.s, lo))
    i_hi = int(np.searchsorted(rb.s, hi, side="right")) - 1
    i_hi = _walk(ra, rb, i_hi, +1, n)
    i_lo = _walk(ra, rb, i_lo, -1, n)
    return min(lo, float(rb.s[i_lo])), max(hi, float(rb.s[max(i_hi, 0)]))


def _walk(ra, rb, i: int, step: int, n: int) -> int:
    """Move index i of b's centreline by `step` while the next point lies within SHARED_SEPARATION
    of a's centreline. Distances are computed lazily in growing chunks, each against the part of
    a's polyline near the chunk (the walk usually stops after a few points; projecting all of b
    onto all of a was the cost of building the index). Same result as the full projection: every
    segment within SHARED_SEPARATION of a chunk point is in the part it is projected onto."""
    chunk = 8
    pa = ra.centerline
    seg = np.sqrt(np.sum(np.diff(pa, axis=0) ** 2, axis=1)).max(initial=0.0)
    while True:
        j0 = i + step
        if not 0 <= j0 < n:
            return i
        j1 = min(j0 + chunk, n) if step > 0 else max(j0 - chunk, -1)
        chunk = min(2 * chunk, 256)
        q = rb.centerline[j0:j1:step] if step > 0 else rb.centerline[j0:(j1 if j1 >= 0 else None):step]
        margin = SHARED_SEPARATION + seg
        near = np.all((pa >= q.min(axis=0) - margin) & (pa <= q.max(axis=0) + margin), axis=1)
        k = np.nonzero(near)[0]
        if len(k) == 0:
            return i
        k0, k1 = int(k[0]), int(k[-1]) + 1
        if k1 - k0 < 2:
            k0, k1 = max(k0 - 1, 0), min(k1 + 1, len(pa))
        d = np.abs(project(pa[k0:k1], ra.s[k0:k1], q)[1])
        far = np.nonzero(~(d < SHARED_SEPARATION))[0]
        if len(far):
            return i + step * int(far[0])
        i = i + step * len(q)
