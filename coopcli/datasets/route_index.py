"""Fast exact point-to-route projection: a coarse grid per route of the segments that can be nearest.

`coopcli.geometry.polyline.project` compares every query with every segment (k x n). A route has
~400 segments, so projecting a million samples that way takes minutes. `RouteGrid` precomputes, once
per route, for every `CELL` x `CELL` grid cell within `BAND` of the route, the few segments that can
hold the nearest point of ANY point in that cell; a query then looks at those segments only.

Exactness: let o be a cell's centre, h its half-diagonal, d_v the distance from o to the nearest
vertex. For any q in the cell the nearest segment j* lies within d* <= |q - o| + d_v <= h + d_v of q,
so within d_v + 2h of o, so one of its end points lies within R = d_v + 2h + L_max / 2 of o (L_max the
longest segment). The candidates of a cell are the segments touching a vertex within R: a superset of
the possible nearest segments, hence the same answer as the brute force (same formulas, ties to the
lowest segment index as `np.argmin` does there). Points outside the band are flagged and projected
through a KD-tree of the vertices (`project_far`, exact too), or skipped by callers that can bound
their score without them (`lower_bound`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from coopcli.geometry.polyline import project
from coopcli.map.scenario import Route

CELL = 0.5  # [m] grid cell size
BAND = 5.0  # [m] cells whose centre is this close to a vertex get a candidate list
BUCKETS = (4, 8, 16, 32, 64, 128)  # candidate-list widths queries are processed in (by their cell's count)
BRUTE_CHUNK = 2048  # queries projected at once by the brute force
FAR_K = 16  # nearest vertices whose segments are tried for a point outside the band
GRID_CHUNK = 4096  # queries projected at once on their candidates (keeps temporaries in cache)


@dataclass(frozen=True)
class RouteGrid:
    """Candidate segments per grid cell of one route.

    origin (2,) [m] lower-left corner, shape (nx, ny) cells of `CELL` m; cell_row (nx * ny,) int32
    row of a cell in `candidates` or -1 outside the band; candidates (m, k) int32 segment indices,
    sorted, padded with each row's first; count (m,) int32 real entries per row.
    """

    points: np.ndarray  # (n, 2) [m]
    s: np.ndarray  # (n,) [m]
    origin: np.ndarray
    shape: tuple[int, int]
    cell_row: np.ndarray
    candidates: np.ndarray
    count: np.ndarray
    tree: cKDTree
    l_max: float  # [m] longest segment

    @classmethod
    def build(cls, points: np.ndarray, s: np.ndarray) -> RouteGrid:
        points = np.asarray(points, dtype=float)
        n_seg = len(points) - 1
        half_diag = CELL * np.sqrt(0.5)
        l_max = float(np.max(np.linalg.norm(np.diff(points, axis=0), axis=1))) if n_seg > 0 else 0.0
        origin = points.min(axis=0) - BAND - CELL
        shape_xy = np.floor((points.max(axis=0) + BAND + CELL - origin) / CELL).astype(int) + 1
        nx, ny = int(shape_xy[0]), int(shape_xy[1])
        # cells within BAND (+ a cell) of some vertex: vertex cell + offsets
        r = int(np.ceil(BAND / CELL)) + 1
        off = np.arange(-r, r + 1)
        ox, oy = np.meshgrid(off, off, indexing="ij")
        keep = np.hypot(ox, oy) * CELL <= BAND + 2 * CELL
        ox, oy = ox[keep], oy[keep]
        vc = np.floor((points - origin) / CELL).astype(int)
        cx = np.clip((vc[:, 0:1] + ox[None]).ravel(), 0, nx - 1)
        cy = np.clip((vc[:, 1:2] + oy[None]).ravel(), 0, ny - 1)
        near = np.zeros(nx * ny, dtype=bool)
        near[cx * ny + cy] = True
        cells = np.flatnonzero(near)
        centre = origin + (np.column_stack([cells // ny, cells % ny]) + 0.5) * CELL
        tree = cKDTree(points)
        d_v, _ = tree.query(centre, k=1)
        in_band = d_v <= BAND
        cells, centre, d_v = cells[in_band], centre[in_band], d_v[in_band]
        radius = d_v + 2 * half_diag + 0.5 * l_max + 1e-9
        owner, verts = _vertices_within(tree, centre, radius, len(points))
        # segments touching each vertex: v - 1 and v (clipped to [0, n_seg - 1]), unique per cell
        n_s = max(n_seg, 1)
        segs = np.clip(np.concatenate([verts - 1, verts]), 0, n_s - 1)
        pair = np.sort(np.concatenate([owner, owner]) * n_s + segs)
        pair = pair[np.r_[True, pair[1:] != pair[:-1]]] if len(pair) else pair
        row, seg = pair // n_s, pair % n_s
        # prune: keep j with dist(o, seg_j) - h <= min_i max_corner dist(corner, seg_i) (a superset of
        # the segments nearest to some point of the cell: mindist(cell, j) >= dist(o, j) - h)
        a, b = points[seg], points[np.minimum(seg + 1, len(points) - 1)]
        d_centre = _point_segment_distance(centre[row], a, b)
        corners = [centre[row] + np.array([dx, dy]) * (0.5 * CELL) for dx in (-1, 1) for dy in (-1, 1)]
        d_far = np.max([_point_segment_distance(c, a, b) for c in corners], axis=0)
        bound = np.full(len(cells), np.inf)
        np.minimum.at(bound, row, d_far)
        keep = d_centre - half_diag <= bound[row] + 1e-9
        row, seg = row[keep], seg[keep]
        count = np.bincount(row, minlength=len(cells)).astype(np.int32)
        width = int(count.max()) if len(count) else 1
        first = np.r_[0, np.cumsum(count)[:-1]].astype(np.int64)
        rank = np.arange(len(row)) - np.repeat(first, count)
        cand = np.empty((len(cells), width), dtype=np.int32)
        cand[:] = seg[np.minimum(first, max(len(seg) - 1, 0))][:, None] if len(seg) else 0
        cand[row, rank] = seg
        cell_row = np.full(nx * ny, -1, dtype=np.int32)
        cell_row[cells] = np.arange(len(cells), dtype=np.int32)
        return cls(points, np.asarray(s, dtype=float), origin, (nx, ny), cell_row, cand, count, tree, l_max)

    @classmethod
    def of_route(cls, route: Route) -> RouteGrid:
        return cls.build(route.centerline, route.s)

    def rows_of(self, xy: np.ndarray) -> np.ndarray:
        """Candidate row (k,) of each query point (k, 2), -1 outside the band."""
        nx, ny = self.shape
        c = np.floor((xy - self.origin) / CELL)
        ok = (c[:, 0] >= 0) & (c[:, 0] < nx) & (c[:, 1] >= 0) & (c[:, 1] < ny)
        row = np.full(len(xy), -1, dtype=np.int32)
        ci = c[ok].astype(np.int64)
        row[ok] = self.cell_row[ci[:, 0] * ny + ci[:, 1]]
        return row

    def project(self, xy: np.ndarray, *, exact_outside: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s (k,), lateral (k,), inside (k,) bool) of query points (k, 2), as `polyline.project`.

        Points outside the band are projected by the brute force when `exact_outside`, else left NaN
        (inside False)."""
        xy = np.asarray(xy, dtype=float)
        s_out = np.full(len(xy), np.nan)
        lat_out = np.full(len(xy), np.nan)
        row = self.rows_of(xy)
        inside = row >= 0
        cnt = np.where(inside, self.count[np.maximum(row, 0)], 0)
        lo = 0
        for width in (*BUCKETS, self.candidates.shape[1]):
            sel = np.flatnonzero(inside & (cnt > lo) & (cnt <= width))
            lo = max(lo, width)
            if len(sel):
                s_out[sel], lat_out[sel] = self._project_candidates_chunked(xy[sel], self.candidates[row[sel], : min(width, self.candidates.shape[1])])
        if exact_outside:
            out = np.flatnonzero(~inside)
            if len(out):
                s_out[out], lat_out[out] = self.project_far(xy[out])
        return s_out, lat_out, inside

    def lower_bound(self, xy: np.ndarray) -> np.ndarray:
        """A lower bound (k,) [m] on the distance of each point to the route: nearest vertex minus
        half the longest segment (the nearest point lies within half a segment of a vertex)."""
        d, _ = self.tree.query(xy, k=1)
        return np.maximum(d - 0.5 * self.l_max, 0.0)

    def project_far(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact projection of points anywhere: the segments touching the FAR_K nearest vertices,
        which hold the nearest point unless a vertex beyond them is within (best distance + half the
        longest segment); those few points get the brute force."""
        n_pts = len(self.points)
        s_out = np.empty(len(xy))
        lat_out = np.empty(len(xy))
        k = min(FAR_K, n_pts)
        if k >= n_pts:
            for i in range(0, len(xy), BRUTE_CHUNK):
                s_out[i : i + BRUTE_CHUNK], lat_out[i : i + BRUTE_CHUNK] = project(self.points, self.s, xy[i : i + BRUTE_CHUNK])
            return s_out, lat_out
        d, v = self.tree.query(xy, k=k)
        n_seg = n_pts - 1
        seg = np.sort(np.clip(np.concatenate([v - 1, v], axis=1), 0, n_seg - 1), axis=1).astype(np.int32)
        s_out[:], lat_out[:] = self._project_candidates_chunked(xy, seg)
        unsure = np.flatnonzero(d[:, -1] <= np.abs(lat_out) + 0.5 * self.l_max + 1e-9)
        for i in range(0, len(unsure), BRUTE_CHUNK):
            j = unsure[i : i + BRUTE_CHUNK]
            s_out[j], lat_out[j] = project(self.points, self.s, xy[j])
        return s_out, lat_out

    def _project_candidates_chunked(self, q: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.empty(len(q))
        lat = np.empty(len(q))
        for i in range(0, len(q), GRID_CHUNK):
            s[i : i + GRID_CHUNK], lat[i : i + GRID_CHUNK] = self._project_candidates(q[i : i + GRID_CHUNK], seg[i : i + GRID_CHUNK])
        return s, lat

    def _project_candidates(self, q: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the formulas of polyline.project, on candidate segments seg (k, w) only
        a = self.points[seg]  # (k, w, 2)
        ab = self.points[seg + 1] - a
        ab2 = np.maximum(ab[..., 0] * ab[..., 0] + ab[..., 1] * ab[..., 1], 1e-12)
        aqx = q[:, 0:1] - a[..., 0]
        aqy = q[:, 1:2] - a[..., 1]
        t = np.clip((aqx * ab[..., 0] + aqy * ab[..., 1]) / ab2, 0.0, 1.0)
        fx = q[:, 0:1] - (a[..., 0] + t * ab[..., 0])
        fy = q[:, 1:2] - (a[..., 1] + t * ab[..., 1])
        d2 = fx * fx + fy * fy
        best = np.argmin(d2, axis=1)
        k = np.arange(len(q))
        b = seg[k, best]
        s_proj = self.s[b] + t[k, best] * np.sqrt(ab2[k, best])
        cross = ab[k, best, 0] * aqy[k, best] - ab[k, best, 1] * aqx[k, best]
        return s_proj, np.sign(cross) * np.sqrt(d2[k, best])


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (k,) of points p (k, 2) to segments a-b (k, 2) each."""
    ab = b - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / ab2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _vertices_within(tree: cKDTree, centre: np.ndarray, radius: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(owner, vertex) pairs: every vertex within radius[i] of centre[i]; vectorized k-nearest queries,
    with k raised for the few centres (inside tight curves) that have more vertices that close."""
    owners, verts = [], []
    todo = np.arange(len(centre))
    k = min(16, n)
    while len(todo):
        d, i = tree.query(centre[todo], k=k)
        d, i = d.reshape(len(todo), k), i.reshape(len(todo), k)
        full = (d[:, -1] <= radius[todo]) & (k < n)
        ok = ~full
        hit = (d <= radius[todo][:, None]) & ok[:, None]
        owners.append(np.broadcast_to(todo[:, None], hit.shape)[hit])
        verts.append(i[hit].astype(np.int64))
        todo = todo[full]
        k = min(4 * k, n)
    if not owners:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(owners).astype(np.int64), np.concatenate(verts)


CORRIDOR_STEP = 0.5  # [m] sampling of the lanes beside a route
BESIDE_LANES = (0.4, 2.6)  # [lane widths] a lane point this far to the side of a route lies beside it (up to two lanes over)
BESIDE_HEADING = np.deg2rad(30.0)  # [rad] ... when its lane heads this close to the route's heading there


@dataclass(frozen=True)
class RouteCorridor:
    """The lanes running beside a route in its direction (other lanes of a multi-lane road or ring),
    as points: a vehicle on them drives the route's corridor after a lane change.

    points (m, 2) [m], heading (m,) [rad] of the lanes there, s (m,) [m] of the route beside them;
    tree: KD-tree of points (None when no lane runs beside)."""

    points: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    tree: cKDTree | None

    @classmethod
    def build(cls, route: Route, lanes, grid: RouteGrid) -> RouteCorridor:
        """From the map's lanes (`Lane` values, any order) that are not on the route."""
        from coopcli.geometry.polyline import headings, resample

        own = set(route.lane_ids)
        pts, hs, ss = [], [], []
        h_route = np.unwrap(route.heading)
        for lane in lanes:
            if lane.id in own or len(lane.centerline) < 2:
                continue
            xy, _, _ = resample(lane.centerline, CORRIDOR_STEP)
            h = headings(xy)
            s, lat, _ = grid.project(xy)
            w = np.interp(s, route.s, route.width)
            dh = np.abs((h - np.interp(s, route.s, h_route) + np.pi) % (2 * np.pi) - np.pi)
            keep = (np.abs(lat) >= BESIDE_LANES[0] * w) & (np.abs(lat) <= BESIDE_LANES[1] * w) & (dh <= BESIDE_HEADING) \
                & (s > route.s[0]) & (s < route.s[-1])
            if keep.any():
                pts.append(xy[keep])
                hs.append(h[keep])
                ss.append(s[keep])
        if not pts:
            return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0), None)
        points = np.vstack(pts)
        return cls(points, np.concatenate(hs), np.concatenate(ss), cKDTree(points))

    def nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (k,) [m], lane heading (k,) [rad]) of the nearest point beside the route to each
        query (k, 2); inf and NaN without lanes beside."""
        if self.tree is None:
            return np.full(len(xy), np.inf), np.full(len(xy), np.nan)
        d, i = self.tree.query(xy, k=1)
        return d, self.heading[i]
