"""Random scenarios with common random numbers, and where a vehicle is reinserted.

A scenario seed fixes everything about the traffic: each slot's route, spawn position and speed,
its driver's parameters and a CAV *ranking* of the slots. The CAVs of share x are the slots ranked
below round(x * N), so the CAVs of 40 % are a subset of those of 60 %, and every planner and share
sees the same vehicles. Spawns are on the approaches upstream of each route's first zone, able to
stop before it at `B_SPAWN`, with safe gaps to every vehicle on a shared path and no rectangle
overlap (so no collision and no right-of-way violation at t = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.compiled import njit
from coopcli.geometry.rectangles import overlap
from coopcli.scene.index import SceneIndex, on_stretch
from coopcli.simulation.hdv import HDVDraw, HDVParams, draw_hdv

CAR_LENGTH = 4.5  # [m]
CAR_WIDTH = 1.8  # [m]
B_SPAWN = 2.0  # [m/s^2] a spawned vehicle can stop before its first stop line at this deceleration
SPAWN_HEADWAY = 1.5  # [s] gap to the vehicle ahead on a shared path: s0 + SPAWN_HEADWAY * v
SPAWN_S0 = 2.0  # [m]
SPAWN_MIN_BEFORE = 5.0  # [m] spawned fronts at least this far before the first stop line (plus braking)
SPAWN_TRIES = 300
SPAWN_REDRAWS = 20
SPAWN_DOWNSTREAM = 0.15  # share of spawns past the last zone (a scene in progress)


@dataclass(frozen=True)
class SimScenario:
    """N slots: route (N,) int, s (N,) [m] centre arc length, v (N,) [m/s], length, width (N,) [m],
    cav_rank (N,) int (a permutation: slot k is a CAV at share x when cav_rank[k] < round(x N)),
    drivers: the per-slot human driver parameters (used where the slot is an HDV), seed."""

    seed: int
    route: np.ndarray
    s: np.ndarray
    v: np.ndarray
    length: np.ndarray
    width: np.ndarray
    cav_rank: np.ndarray
    drivers: HDVDraw

    @property
    def n(self) -> int:
        return len(self.route)

    def cav_mask(self, share: float) -> np.ndarray:
        """(N,) bool: exactly round(share * N) CAVs, nested across shares."""
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"cav_share must be in [0, 1], got {share}")
        return self.cav_rank < int(round(share * self.n))


def first_stop(idx: SceneIndex) -> np.ndarray:
    """(R,) [m]: stop line of each route's first zone (its scene entry border where it has none)."""
    return idx.derived("first_stop", lambda: _first_stop(idx))


def _first_stop(idx: SceneIndex) -> np.ndarray:
    st = np.where(idx.rz_valid, idx.rz_stop, np.inf).min(axis=1)
    out = np.where(np.isfinite(st), st, 0.5 * idx.length)
    out.flags.writeable = False  # shared by every caller of the index
    return out


def gap_ok(idx: SceneIndex, r: int, s: float, v: float, hl: float, routes: np.ndarray, ss: np.ndarray,
           vs: np.ndarray, hls: np.ndarray, s0: float = SPAWN_S0, headway: float = SPAWN_HEADWAY) -> bool:
    """A vehicle on route r at centre s with speed v keeps s0 + headway * v to the vehicle ahead and
    the vehicle behind keeps s0 + headway * its speed, on every shared path (others: arrays (K,)).
    Compiled (the simulator asks for every waiting slot in every step); `gap_ok_numpy` is the reference."""
    if len(routes) == 0:
        return True
    return not _gap_bad(idx.sh_valid[r], idx.sh_lo[r], idx.sh_hi[r], idx.sh_off[r], float(s), float(v), float(hl),
                        np.asarray(routes, dtype=np.intp), np.asarray(ss, dtype=np.float64),
                        np.asarray(vs, dtype=np.float64), np.asarray(hls, dtype=np.float64), float(s0), float(headway))


@njit(cache=True)
def _gap_bad(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, off: np.ndarray, s: float, v: float, hl: float,
             routes: np.ndarray, ss: np.ndarray, vs: np.ndarray, hls: np.ndarray, s0: float, headway: float) -> bool:
    """Some other vehicle k is too close (`gap_ok_numpy`'s test, element by element); valid, lo, hi, off
    (R, S): route r's rows of the index's shared stretches (`on_shared`)."""
    for k in range(routes.shape[0]):
        if _too_close(valid, lo, hi, off, s, v, hl, routes[k], ss[k], vs[k], hls[k], s0, headway):
            return True
    return False


@njit(cache=True, inline="always")
def _too_close(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, off: np.ndarray, s: float, v: float, hl: float,
               rb: int, sk: float, vk: float, hlk: float, s0: float, headway: float) -> bool:
    """`_gap_bad`'s test of one other vehicle (route rb, centre sk, speed vk, half length hlk)."""
    for q in range(valid.shape[1]):
        on, p = on_stretch(valid[rb, q], lo[rb, q], hi[rb, q], off[rb, q], sk, hlk)
        if not on:
            continue
        d = p - s
        bumper = abs(d) - hl - hlk
        if (d >= 0 and bumper < s0 + headway * v) or (d < 0 and bumper < s0 + headway * vk):
            return True
    return False


def gap_ok_numpy(idx: SceneIndex, r: int, s: float, v: float, hl: float, routes: np.ndarray, ss: np.ndarray,
                 vs: np.ndarray, hls: np.ndarray, s0: float = SPAWN_S0, headway: float = SPAWN_HEADWAY) -> bool:
    """`gap_ok` in numpy (the reference; `SceneIndex.on_path` carries the others into r's frame)."""
    if len(routes) == 0:
        return True
    on, pos = idx.on_path(r, routes, ss, hls)  # (K, S)
    d = pos - s  # other's centre ahead of ours in our frame
    bumper = np.abs(d) - hl - hls[:, None]
    ahead_bad = (d >= 0) & (bumper < s0 + headway * v)
    behind_bad = (d < 0) & (bumper < s0 + headway * vs[:, None])
    return not bool(np.any(on & (ahead_bad | behind_bad)))


def sample_scenario(idx: SceneIndex, s_exit: np.ndarray, seed: int, n: int = 10,
                    hdv: HDVParams = HDVParams()) -> SimScenario:
    """Draw a scenario (pure function of idx, the routes' exit borders s_exit (R,) [m], seed, n and
    the HDV distributions). SPAWN_DOWNSTREAM of the spawns are past the last zone. When the
    vehicles do not fit, the whole draw is repeated from the next sub-stream of the seed."""
    for redraw in range(SPAWN_REDRAWS):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7, redraw]))
        try:
            return _sample(idx, s_exit, int(seed), rng, n, hdv)
        except _NoFit:
            continue
    # last resort (dense scenes: many vehicles on few short approaches): every vehicle spawns
    # standing (gaps of s0 only), and one that finds no random spot queues at the first free spot
    # upstream of its first stop line (routes start >= 100 m before the scene border)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7, SPAWN_REDRAWS]))
    try:
        return _sample(idx, s_exit, int(seed), rng, n, hdv, standing=True)
    except _NoFit:
        pass
    raise ValueError(f"could not place {n} vehicles without conflict (seed {seed}, {SPAWN_REDRAWS} draws)")


class _NoFit(Exception):
    pass


def _sample(idx: SceneIndex, s_exit: np.ndarray, seed: int, rng: np.random.Generator, n: int,
            hdv: HDVParams, standing: bool = False) -> SimScenario:
    n_r = idx.n_routes
    stop0 = first_stop(idx)
    last_target = np.where(idx.rz_valid, idx.rz_target, -np.inf).max(axis=1)
    last_target = np.where(np.isfinite(last_target), last_target, stop0)
    route = np.zeros(n, dtype=np.intp)
    s = np.zeros(n)
    v = np.zeros(n)
    length = np.full(n, CAR_LENGTH)
    width = np.full(n, CAR_WIDTH)
    hl = 0.5 * length
    placed = 0
    for k in range(n):
        for attempt in range(SPAWN_TRIES):
            r = int(rng.integers(0, n_r))
            vmax = float(idx.grid_vmax[r, 0])
            # later attempts spawn slower (shorter safe gaps), so dense scenes still fit
            vk = float(rng.uniform(0.3, 1.0) * vmax * (1.0 - attempt / SPAWN_TRIES))
            vk = 0.0 if standing else vk
            hi = stop0[r] - hl[k] - SPAWN_MIN_BEFORE - vk * vk / (2 * B_SPAWN)
            lo = hl[k] + 1.0
            if rng.uniform() < SPAWN_DOWNSTREAM or hi <= lo:
                # past the last zone, before the exit border: no right of way left to violate
                lo = last_target[r] + hl[k] + 1.0
                hi = s_exit[r] - hl[k]
                if hi <= lo:
                    continue
            sk = float(rng.uniform(lo, hi))
            if not gap_ok(idx, r, sk, vk, hl[k], route[:k], s[:k], v[:k], hl[:k]):
                continue
            if k and _overlaps_any(idx, r, sk, length[k], width[k], route[:k], s[:k], length[:k], width[:k]):
                continue
            route[k], s[k], v[k] = r, sk, vk
            placed += 1
            break
        else:
            fit = _queue_spot(idx, stop0, rng, k, hl, length, width, route, s, v) if standing else None
            if fit is None:
                raise _NoFit
            route[k], s[k], v[k] = fit
    rank = np.argsort(rng.permutation(n))  # rank[k]: position of slot k in a random order
    drivers = draw_hdv(hdv, rng, n)
    return SimScenario(seed=int(seed), route=route, s=s, v=v, length=length, width=width, cav_rank=rank,
                       drivers=drivers)


def _queue_spot(idx, stop0, rng, k, hl, length, width, route, s, v):
    """(route, s, 0.0) of a standing spawn for vehicle k: routes in random order, from the first stop
    line upstream in 1 m steps, the first spot with safe gaps and no overlap; None if none."""
    for r in rng.permutation(idx.n_routes):
        sk = float(stop0[r] - hl[k] - SPAWN_MIN_BEFORE)
        while sk >= hl[k] + 1.0:
            if gap_ok(idx, int(r), sk, 0.0, hl[k], route[:k], s[:k], v[:k], hl[:k]) and not (
                    k and _overlaps_any(idx, int(r), sk, length[k], width[k], route[:k], s[:k], length[:k], width[:k])):
                return int(r), sk, 0.0
            sk -= 1.0
    return None


def _overlaps_any(idx: SceneIndex, r: int, s: float, length: float, width: float, routes: np.ndarray,
                  ss: np.ndarray, lengths: np.ndarray, widths: np.ndarray, inflate: float = 1.0) -> bool:
    (xy, h) = idx.pose(np.array([r]), np.array([s]))
    (xy2, h2) = idx.pose(routes, ss)
    return bool(np.any(overlap(xy, h, length + inflate, width + inflate, xy2, h2, lengths + inflate,
                               widths + inflate)))


def reinsert_position(idx: SceneIndex, r: int, v: float, hl: float, before: float, routes: np.ndarray,
                      ss: np.ndarray, vs: np.ndarray, hls: np.ndarray, step: float = 1.0) -> float | None:
    """Centre s on route r with the front >= `before` metres before the first zone, moved back in
    `step` metres until the gaps to every vehicle on a shared path are safe; None if none fits.

    A route that starts less than `before` before its first zone (maps drawn only a few tens of
    metres around a real junction, e.g. inD bendplatz) reinserts at its start: without this its
    vehicles were never reinserted and the scene emptied after one trip each. Give such a
    vehicle at most `reinsert_speed` (it must be able to stop before the zone).
    The search is `_fit`'s (the simulator's scan runs it too): here on slot 0 of a slot array
    whose other slots are the others (route, centre, speed, half length (K,)), valid, of one group."""
    k = len(routes)
    valid = np.arange(k + 1) > 0
    slot_route = np.concatenate([[r], np.asarray(routes, dtype=np.intp)]).astype(np.intp)
    slot_s = np.concatenate([[0.0], np.asarray(ss, dtype=np.float64)])  # slot 0's own centre is not read
    slot_v = np.concatenate([[float(v)], np.asarray(vs, dtype=np.float64)])
    slot_hl = np.concatenate([[float(hl)], np.asarray(hls, dtype=np.float64)])
    fits, pos = _fit(0, valid, np.zeros(k + 1, dtype=np.intp), slot_route, slot_s, slot_v, slot_hl, first_stop(idx),
                     float(before), float(step), idx.sh_valid, idx.sh_lo, idx.sh_hi, idx.sh_off, float(SPAWN_S0),
                     float(SPAWN_HEADWAY))
    return float(pos) if fits else None


def next_reinsertion(idx: SceneIndex, i0: int, valid: np.ndarray, group: np.ndarray, route: np.ndarray, s: np.ndarray,
                     v: np.ndarray, hl: np.ndarray, before: float, step: float = 1.0) -> tuple[int, float]:
    """The first empty slot i >= i0 that `reinsert_position` places, among the valid slots of its own
    group (run), and its centre s [m]; (-1, 0.0) if none. Slots (N,): valid, group (int, ascending),
    route, s, v [m/s], hl [m]. Compiled: the simulator scans every waiting slot in every step
    (`next_reinsertion_numpy` is the reference of the scan)."""
    i, pos = _next_fit(int(i0), valid, np.asarray(group, dtype=np.intp), np.asarray(route, dtype=np.intp), s, v, hl,
                       first_stop(idx), float(before), float(step), idx.sh_valid, idx.sh_lo, idx.sh_hi, idx.sh_off,
                       float(SPAWN_S0), float(SPAWN_HEADWAY))
    return int(i), float(pos)


@njit(cache=True)
def _next_fit(i0: int, valid: np.ndarray, group: np.ndarray, route: np.ndarray, s: np.ndarray, v: np.ndarray,
              hl: np.ndarray, stop0: np.ndarray, before: float, step: float, sh_valid: np.ndarray, sh_lo: np.ndarray,
              sh_hi: np.ndarray, sh_off: np.ndarray, s0: float, headway: float) -> tuple[int, float]:
    for i in range(i0, valid.shape[0]):
        if valid[i]:
            continue
        fits, x = _fit(i, valid, group, route, s, v, hl, stop0, before, step, sh_valid, sh_lo, sh_hi, sh_off, s0,
                       headway)
        if fits:
            return i, x
    return -1, 0.0


@njit(cache=True)
def _fit(i: int, valid: np.ndarray, group: np.ndarray, route: np.ndarray, s: np.ndarray, v: np.ndarray,
         hl: np.ndarray, stop0: np.ndarray, before: float, step: float, sh_valid: np.ndarray, sh_lo: np.ndarray,
         sh_hi: np.ndarray, sh_off: np.ndarray, s0: float, headway: float) -> tuple[bool, float]:
    """THE reinsertion search of slot i among the valid slots j of its group (`reinsert_position`): the
    centre from max(stop0[route[i]] - before - hl[i], hl[i]) back in `step` [m] while some j is too close
    (`_too_close`); (True, that centre [m]) or (False, 0.0) when it would pass hl[i]."""
    r = route[i]
    x = stop0[r] - before - hl[i]
    if hl[i] > x:  # (Python's max(x, hl): x unless hl is larger)
        x = hl[i]
    while x >= hl[i]:
        bad = False
        for j in range(valid.shape[0]):
            if valid[j] and group[j] == group[i] and _too_close(sh_valid[r], sh_lo[r], sh_hi[r], sh_off[r], x, v[i],
                                                                hl[i], route[j], s[j], v[j], hl[j], s0, headway):
                bad = True
                break
        if not bad:
            return True, x
        x -= step
    return False, 0.0


def next_reinsertion_numpy(idx: SceneIndex, i0: int, valid: np.ndarray, group: np.ndarray, route: np.ndarray,
                           s: np.ndarray, v: np.ndarray, hl: np.ndarray, before: float,
                           step: float = 1.0) -> tuple[int, float]:
    """`next_reinsertion` by `reinsert_position` slot by slot (the reference of the scan: which empty
    slot is placed first, and which slots are its others; the search is the one `_fit`)."""
    for i in np.nonzero(~valid[i0:])[0] + i0:
        others = valid & (group == group[i])
        pos = reinsert_position(idx, int(route[i]), float(v[i]), float(hl[i]), before, route[others], s[others],
                                v[others], hl[others], step)
        if pos is not None:
            return int(i), pos
    return -1, 0.0


def reinsert_speed(idx: SceneIndex, r: int, s: float, hl: float, v: float) -> float:
    """[m/s] v capped so that a vehicle reinserted at centre s on route r can stop SPAWN_MIN_BEFORE
    before its first stop line at B_SPAWN (binds only where the route starts close to its first zone)."""
    room = max(float(first_stop(idx)[r]) - (s + hl) - SPAWN_MIN_BEFORE, 0.0)
    return float(min(v, np.sqrt(2.0 * B_SPAWN * room)))
