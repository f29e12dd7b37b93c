"""Oriented rectangles (vehicle footprints) and their overlap by the separating axis theorem.

A rectangle is its centre (x, y) [m], heading [rad] (direction of its length axis), length [m]
and width [m]. Everything is batched: leading dimensions broadcast, pairs are explicit so that
callers can test only the pairs that matter (e.g. after a bounding-circle prefilter).
Shared by the scene predictor and the simulator.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from coopcli.compiled import njit


def corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Corners (..., 4, 2) [m] counter-clockwise from the front-left corner.

    center (..., 2), heading (...), length (...), width (...), all broadcastable.
    """
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = 0.5 * np.asarray(length), 0.5 * np.asarray(width)
    fwd = np.stack([c * hl, s * hl], axis=-1)
    left = np.stack([-s * hw, c * hw], axis=-1)
    return np.stack([fwd + left, -fwd + left, -fwd - left, fwd - left], axis=-2) + np.asarray(center)[..., None, :]


def overlap(
    center_a: np.ndarray,
    heading_a: np.ndarray,
    length_a: np.ndarray,
    width_a: np.ndarray,
    center_b: np.ndarray,
    heading_b: np.ndarray,
    length_b: np.ndarray,
    width_b: np.ndarray,
) -> np.ndarray:
    """Whether rectangle a overlaps rectangle b, element-wise over the broadcast leading shape.

    Separating axis theorem for two oriented rectangles: they are disjoint iff on one of the
    four axes (the length and width axes of each) the distance of the centres projected on the
    axis exceeds the sum of the two half-extents projected on it. Touching counts as overlap.
    center_* (..., 2), others (...). Returns bool (...).
    """
    d = np.asarray(center_b) - np.asarray(center_a)
    dx, dy = d[..., 0], d[..., 1]
    ca, sa = np.cos(heading_a), np.sin(heading_a)
    cb, sb = np.cos(heading_b), np.sin(heading_b)
    hla, hwa = 0.5 * np.asarray(length_a), 0.5 * np.asarray(width_a)
    hlb, hwb = 0.5 * np.asarray(length_b), 0.5 * np.asarray(width_b)
    return ~separated(dx, dy, ca, sa, cb, sb, hla, hwa, hlb, hwb)


def separated(dx, dy, ca, sa, cb, sb, hla, hwa, hlb, hwb):
    """THE separating-axis test of two oriented rectangles: centre offset (dx, dy) [m] of b from a,
    cos / sin of their headings, half lengths / widths [m]; True where an axis separates them.
    Element-wise for numpy arrays and for the scalars of compiled kernels (the simulator's
    collision kernel compiles this very function)."""
    # cos/sin of the relative heading: projections of b's axes on a's axes
    cab = np.abs(ca * cb + sa * sb)
    sab = np.abs(sa * cb - ca * sb)
    sep = np.abs(dx * ca + dy * sa) > hla + hlb * cab + hwb * sab  # a's length axis
    sep = sep | (np.abs(-dx * sa + dy * ca) > hwa + hlb * sab + hwb * cab)  # a's width axis
    sep = sep | (np.abs(dx * cb + dy * sb) > hlb + hla * cab + hwa * sab)  # b's length axis
    return sep | (np.abs(-dx * sb + dy * cb) > hwb + hla * sab + hwa * cab)  # b's width axis


def pairwise_overlap(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray,
                     valid: np.ndarray | None = None) -> np.ndarray:
    """collide[..., i, j]: rectangle i overlaps rectangle j (i != j), for all pairs at once.

    center (..., N, 2), heading (..., N), length and width (N,), valid (N,) optional mask
    (invalid rectangles collide with nothing). Returns a symmetric bool (..., N, N).
    """
    center = np.asarray(center, dtype=float)
    heading = np.asarray(heading, dtype=float)
    lead = heading.shape[:-1]
    n = heading.shape[-1]
    # move the vehicle axis first: (N, L) arrays, L = all leading elements
    x = np.moveaxis(center[..., 0], -1, 0).reshape(n, -1)
    y = np.moveaxis(center[..., 1], -1, 0).reshape(n, -1)
    h = np.moveaxis(heading, -1, 0).reshape(n, -1)
    hit, ia, ib = pair_overlap(x, y, h, length, width, valid)
    out = np.zeros((n, n) + hit.shape[1:], dtype=bool)
    out[ia, ib] = hit
    out[ib, ia] = hit
    return np.moveaxis(out.reshape(n, n, *lead), (0, 1), (-2, -1))


def pair_overlap(x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray,
                 valid: np.ndarray | None = None, pairs: tuple[np.ndarray, np.ndarray] | None = None):
    """Overlap of rectangle pairs over many samples, vehicle axis first.

    x, y, heading (N, L): N rectangles at L samples (time steps x batch); length, width (N,) [m];
    valid (N,) optional; pairs: (ia, ib) index arrays (P,) (default: all i < j).
    Returns (hit (P, L) bool, ia, ib). Only pairs whose bounding circles touch are tested with
    the separating axis theorem.
    """
    ia, ib, r2 = _pairs(x.shape[0], length, width, valid, pairs, x.dtype)
    # near[p, l]: bounding circles of pair p touch at sample l
    near = _dist2(x, y, ia, ib, slice(None)) <= r2[:, None]
    hit = np.zeros(near.shape, dtype=bool)
    p, ll = np.nonzero(near)
    hit[p, ll] = _sat(x, y, heading, length, width, ia[p], ib[p], ll)
    return hit, ia, ib


def pair_overlap_blocks(x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray,
                        valid: np.ndarray | None, block: int) -> tuple[np.ndarray, ...]:
    """`pair_overlap` as the list of hits, for samples that come in blocks of nearby positions
    (e.g. the B candidates of one time step, or a few consecutive steps of one candidate): blocks
    of `block` consecutive samples, the last one shorter when block does not divide L. Returns (p, l, ia, ib): pair p =
    (ia[p], ib[p]) overlaps at sample l, for every hit of `pair_overlap` (the same pairs, order
    by p then l). Only blocks where the pair's bounding boxes over the block come within the
    bounding circles are tested sample by sample; in the dtype of x, the box gap never exceeds a
    sample's distance (rounding is monotone), so no hit is lost."""
    n, n_l = x.shape
    ia, ib, r2 = _pairs(n, length, width, valid, None, x.dtype)
    p, ll = _near_samples(x, y, ia, ib, r2, block)
    hit = _sat(x, y, heading, length, width, ia[p], ib[p], ll)
    return p[hit], ll[hit], ia, ib


@njit(cache=True)
def hits_by_batch(p: np.ndarray, ll: np.ndarray, ia: np.ndarray, ib: np.ndarray, s: np.ndarray, s_max: np.ndarray,
                  b_n: int, n: int) -> np.ndarray:
    """hit[b, i, j] (B, N, N) bool, symmetric: the hits (p, ll) of `pair_overlap_blocks` on samples
    laid out as l = step * B + b, counting a hit only where both vehicles are within their reach:
    s[i, l] <= s_max[i] (s (N, L), s_max (N,) [m], e.g. still in the world).
    `hits_by_batch_numpy`: the reference."""
    out = np.zeros((b_n, n, n), dtype=np.bool_)
    for h in range(len(p)):
        a, b, l = ia[p[h]], ib[p[h]], ll[h]
        if s[a, l] <= s_max[a] and s[b, l] <= s_max[b]:
            out[l % b_n, a, b] = True
            out[l % b_n, b, a] = True
    return out


def hits_by_batch_numpy(p: np.ndarray, ll: np.ndarray, ia: np.ndarray, ib: np.ndarray, s: np.ndarray,
                        s_max: np.ndarray, b_n: int, n: int) -> np.ndarray:
    """`hits_by_batch` as array expressions (the reference)."""
    keep = s <= s_max[:, None]  # (N, L)
    ok = keep[ia[p], ll] & keep[ib[p], ll]
    pair_hit = np.zeros((len(ia), b_n), dtype=bool)  # (P, B)
    pair_hit[p[ok], ll[ok] % b_n] = True
    out = np.zeros((b_n, n, n), dtype=bool)
    out[:, ia, ib] = pair_hit.T
    out[:, ib, ia] = pair_hit.T
    return out


@njit(cache=True)
def _near_samples(x: np.ndarray, y: np.ndarray, ia: np.ndarray, ib: np.ndarray, r2: np.ndarray,
                  block: int) -> tuple[np.ndarray, np.ndarray]:
    """(p, l): the samples l where pair p's bounding circles touch (squared centre distance <= r2[p]),
    by p then l, testing only the blocks where the pair's bounding boxes over the block come that
    close (the last block holds the rest when block does not divide L). x, y (N, L) [m], all
    arithmetic in their dtype (as numpy's would be)."""
    n, n_l = x.shape
    n_k = (n_l + block - 1) // block
    x_lo, x_hi = np.empty((n, n_k), dtype=x.dtype), np.empty((n, n_k), dtype=x.dtype)
    y_lo, y_hi = np.empty((n, n_k), dtype=y.dtype), np.empty((n, n_k), dtype=y.dtype)
    for i in range(n):
        for k in range(n_k):
            xl = xh = x[i, k * block]
            yl = yh = y[i, k * block]
            for o in range(1, min(block, n_l - k * block)):
                xv, yv = x[i, k * block + o], y[i, k * block + o]
                xl, xh = min(xl, xv), max(xh, xv)
                yl, yh = min(yl, yv), max(yh, yv)
            x_lo[i, k], x_hi[i, k], y_lo[i, k], y_hi[i, k] = xl, xh, yl, yh
    # the blocks whose boxes come that close, by p then k; then their samples counted and filled in
    near_p, near_k = np.empty(len(ia) * n_k, dtype=np.intp), np.empty(len(ia) * n_k, dtype=np.intp)
    n_near = 0
    for p in range(len(ia)):
        a, b = ia[p], ib[p]
        for k in range(n_k):
            gx = max(x_lo[b, k] - x_hi[a, k], x_lo[a, k] - x_hi[b, k])
            gy = max(y_lo[b, k] - y_hi[a, k], y_lo[a, k] - y_hi[b, k])
            # a gap below 0 counts as 0 (gx * 0 keeps the dtype)
            g2 = (gx * gx if gx > 0 else gx * 0) + (gy * gy if gy > 0 else gy * 0)
            if g2 <= r2[p]:
                near_p[n_near], near_k[n_near] = p, k
                n_near += 1
    count = 0
    for rep in range(2):  # count, then fill
        if rep:
            p_out, l_out = np.empty(count, dtype=np.intp), np.empty(count, dtype=np.intp)
            count = 0
        for q in range(n_near):
            p, k = near_p[q], near_k[q]
            a, b = ia[p], ib[p]
            for ll in range(k * block, min((k + 1) * block, n_l)):
                dx = x[b, ll] - x[a, ll]
                dy = y[b, ll] - y[a, ll]
                if dx * dx + dy * dy <= r2[p]:
                    if rep:
                        p_out[count], l_out[count] = p, ll
                    count += 1
    return p_out, l_out


def _pairs(n: int, length: np.ndarray, width: np.ndarray, valid: np.ndarray | None,
           pairs: tuple[np.ndarray, np.ndarray] | None, dtype) -> tuple[np.ndarray, ...]:
    """The pairs (ia, ib) to test (default all i < j, both valid) and their squared sums of
    bounding-circle radii (in dtype)."""
    ia, ib = _upper_pairs(n) if pairs is None else pairs
    if valid is not None and not valid.all():
        keep = valid[ia] & valid[ib]
        ia, ib = ia[keep], ib[keep]
    radius = 0.5 * np.hypot(np.asarray(length, dtype=float), np.asarray(width, dtype=float))
    return ia, ib, ((radius[ia] + radius[ib]) ** 2).astype(dtype)


@lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """np.triu_indices(n, k=1), remembered per n (read-only)."""
    ia, ib = np.triu_indices(n, k=1)
    ia.flags.writeable = ib.flags.writeable = False
    return ia, ib


def _dist2(x: np.ndarray, y: np.ndarray, a, b, cols) -> np.ndarray:
    """Squared centre distances of rectangles a and b at samples cols (index arrays or a slice)."""
    dx = x[b, cols] - x[a, cols]
    dx *= dx
    dy = y[b, cols] - y[a, cols]
    dy *= dy
    dx += dy
    return dx


def _sat(x, y, heading, length, width, a: np.ndarray, b: np.ndarray, ll: np.ndarray) -> np.ndarray:
    """`overlap` of rectangles a and b (index arrays) at samples ll: cos / sin in numpy, as `overlap`
    takes them, the separating-axis test compiled over the samples (the same arithmetic, in the
    same dtypes: a per-sample numpy call costs more than the test for the few samples here)."""
    ha, hb = heading[a, ll], heading[b, ll]
    hl = 0.5 * np.asarray(length, dtype=float)
    hw = 0.5 * np.asarray(width, dtype=float)
    return ~_separated_at(x, y, np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb), hl, hw, a, b, ll)


_separated_jit = njit(cache=True, inline="always")(separated)


@njit(cache=True)
def _separated_at(x: np.ndarray, y: np.ndarray, ca: np.ndarray, sa: np.ndarray, cb: np.ndarray, sb: np.ndarray,
                  hl: np.ndarray, hw: np.ndarray, a: np.ndarray, b: np.ndarray, ll: np.ndarray) -> np.ndarray:
    """(P,) bool `separated` of rectangles a[p] and b[p] at sample ll[p]: x, y (N, L) [m]; ca .. sb (P,)
    cos / sin of their headings there; hl, hw (N,) [m] half lengths / widths."""
    out = np.empty(len(a), dtype=np.bool_)
    for p in range(len(a)):
        i, j, k = a[p], b[p], ll[p]
        out[p] = _separated_jit(x[j, k] - x[i, k], y[j, k] - y[i, k], ca[p], sa[p], cb[p], sb[p], hl[i], hw[i],
                                hl[j], hw[j])
    return out


CHUNK = 16  # grid cells per chunk box of `chunk_boxes`


def chunk_boxes(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """lo, hi (R, ceil(Mc / CHUNK)): the least and greatest value of each CHUNK consecutive cells of
    each row of a grid g (R, Mc) (the last chunk: the cells left), in g's dtype."""
    r, mc = g.shape
    m = -(-mc // CHUNK) * CHUNK
    p = np.concatenate([g, np.repeat(g[:, -1:], m - mc, axis=1)], axis=1).reshape(r, -1, CHUNK)
    return np.ascontiguousarray(p.min(axis=2)), np.ascontiguousarray(p.max(axis=2))


@njit(cache=True)
def rollout_overlaps(gx: np.ndarray, gy: np.ndarray, gc: np.ndarray, gs: np.ndarray, cx_lo: np.ndarray,
                     cx_hi: np.ndarray, cy_lo: np.ndarray, cy_hi: np.ndarray, route: np.ndarray, s: np.ndarray,
                     scale, half, length: np.ndarray, width: np.ndarray, valid: np.ndarray, s_max: np.ndarray,
                     steps: int) -> np.ndarray:
    """hit[b, i, j] (B, N, N) bool, symmetric: in rollout b the rectangles of valid vehicles i and j
    overlap at some sample where both are within their reach (s <= s_max (N,) [m]): the poses at the
    nearest grid cell int(s * scale + half) (at most the last; scale, half in the dtype of s) of
    route (N,) int on the grid gx, gy (R, Mc) float32 [m] with cos / sin of its heading gc, gs (numpy's,
    per cell) and the grid's `chunk_boxes` cx_lo .. cy_hi; s (B, N, T+1) [m]; length, width (N,)
    float64 [m]. In one pass, bit for bit the hits of `SceneIndex.pose_nearest`, `pair_overlap_blocks`
    and `hits_by_batch`: the same cells and the same arithmetic in the same dtypes. Only pairs whose
    boxes over the whole horizon, then over a block of `steps` steps of one rollout, come within the
    bounding circles are tested sample by sample; a block's box holds the chunks of the cells between
    its least and greatest cell (the cell is monotone in s), so it holds every sample's pose and no
    hit is lost."""
    b_n, n, n_t1 = s.shape
    mc = gx.shape[1]
    fx, fy, fc, fs = gx.ravel(), gy.ravel(), gc.ravel(), gs.ravel()
    n_k = (n_t1 + steps - 1) // steps
    bx = np.empty((n, b_n, n_k, 4), dtype=gx.dtype)  # x lo, x hi, y lo, y hi per vehicle, rollout, block
    box = np.empty((n, 4), dtype=gx.dtype)  # the same over the whole horizon
    for i in range(n):
        if not valid[i]:
            continue
        r = route[i]
        r0 = r * mc
        box[i, 0], box[i, 1], box[i, 2], box[i, 3] = np.inf, -np.inf, np.inf, -np.inf
        for b in range(b_n):
            for kb in range(n_k):
                k0, k1 = kb * steps, min((kb + 1) * steps, n_t1)
                lo_s = hi_s = s[b, i, k0]
                nan = lo_s != lo_s
                for k in range(k0 + 1, k1):
                    v = s[b, i, k]
                    lo_s = v if v < lo_s else lo_s
                    hi_s = v if v > hi_s else hi_s
                    nan |= v != v
                lo, hi = _cell(lo_s, scale, half, mc), _cell(hi_s, scale, half, mc)
                if not nan and 0 <= lo <= hi:
                    c0, c1 = lo // CHUNK, hi // CHUNK
                    xl, xh, yl, yh = cx_lo[r, c0], cx_hi[r, c0], cy_lo[r, c0], cy_hi[r, c0]
                    for c in range(c0 + 1, c1 + 1):
                        xl, xh = min(xl, cx_lo[r, c]), max(xh, cx_hi[r, c])
                        yl, yh = min(yl, cy_lo[r, c]), max(yh, cy_hi[r, c])
                else:  # a cell below 0 (s < 0, NaN) is read from the end of the flat grid: box the samples' own poses
                    q = _cell(s[b, i, k0], scale, half, mc) + r0
                    xl = xh = fx[q]
                    yl = yh = fy[q]
                    for k in range(k0, k1):
                        q = _cell(s[b, i, k], scale, half, mc) + r0
                        xl, xh = min(xl, fx[q]), max(xh, fx[q])
                        yl, yh = min(yl, fy[q]), max(yh, fy[q])
                bx[i, b, kb, 0], bx[i, b, kb, 1], bx[i, b, kb, 2], bx[i, b, kb, 3] = xl, xh, yl, yh
                box[i, 0], box[i, 1] = min(box[i, 0], xl), max(box[i, 1], xh)
                box[i, 2], box[i, 3] = min(box[i, 2], yl), max(box[i, 3], yh)
    out = np.zeros((b_n, n, n), dtype=np.bool_)
    for a in range(n):
        if not valid[a]:
            continue
        ra = route[a] * mc
        for c in range(a + 1, n):
            if not valid[c]:
                continue
            rc = route[c] * mc
            # `_pairs`: the squared sum of the bounding-circle radii, in the grid's dtype
            d = 0.5 * np.hypot(length[a], width[a]) + 0.5 * np.hypot(length[c], width[c])
            r2 = np.float32(d * d)
            if not _boxes_near(box[a, 0], box[a, 1], box[a, 2], box[a, 3], box[c, 0], box[c, 1], box[c, 2], box[c, 3],
                               r2):
                continue
            for b in range(b_n):
                for kb in range(n_k):
                    if out[b, a, c]:
                        break
                    if not _boxes_near(bx[a, b, kb, 0], bx[a, b, kb, 1], bx[a, b, kb, 2], bx[a, b, kb, 3],
                                       bx[c, b, kb, 0], bx[c, b, kb, 1], bx[c, b, kb, 2], bx[c, b, kb, 3], r2):
                        continue
                    for k in range(kb * steps, min((kb + 1) * steps, n_t1)):
                        sa, sc = s[b, a, k], s[b, c, k]
                        if not (sa <= s_max[a] and sc <= s_max[c]):
                            continue
                        qa, qc = _cell(sa, scale, half, mc) + ra, _cell(sc, scale, half, mc) + rc
                        dx = fx[qc] - fx[qa]
                        dy = fy[qc] - fy[qa]
                        if dx * dx + dy * dy <= r2 and not _separated_jit(
                                dx, dy, fc[qa], fs[qa], fc[qc], fs[qc], 0.5 * length[a], 0.5 * width[a],
                                0.5 * length[c], 0.5 * width[c]):
                            out[b, a, c] = out[b, c, a] = True
                            break
    return out


@njit(cache=True, inline="always")
def _cell(s: float, scale, half, mc: int) -> int:
    """The nearest grid cell of arc length s on a route of mc cells (`SceneIndex.pose_nearest`)."""
    return min(int(s * scale + half), mc - 1)


@njit(cache=True, inline="always")
def _boxes_near(axl, axh, ayl, ayh, cxl, cxh, cyl, cyh, r2) -> bool:
    """Two boxes (x lo / hi, y lo / hi) come within squared distance r2 (`_near_samples`' test)."""
    gx = max(cxl - axh, axl - cxh)
    gy = max(cyl - ayh, ayl - cyh)
    # a gap below 0 counts as 0 (gx * 0 keeps the dtype)
    return (gx * gx if gx > 0 else gx * 0) + (gy * gy if gy > 0 else gy * 0) <= r2
