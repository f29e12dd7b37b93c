"""The CAVs' longitudinal motion planner: IDM-like car following and halting, space-time
constraints, conservative gap acceptance, acceleration and jerk limits.

* A `t_min` constraint at a stop line is a halt line as long as the CAV could reach the line before
  t_min even accelerating at `a_max` up to the route's highest speed limit (the earliest possible
  arrival). Once released, every later arrival is at least as late, so the front never crosses
  the line before t_min (the acceleration never exceeds `a_max`).
* A `t_max` constraint at a target line: the CAV does not yield to the partner of that pair (the
  set puts it first) and drives at its desired speed to meet it.
* Everyone else: it yields where the map gives the other vehicle right of way (assuming every
  route the other may still take, except CAVs on its NC list) unless the gap is accepted with
  `critical_gap`, never enters an occupied zone, and follows its leader.
* A constraint it cannot meet (it cannot stop before a t_min line with `b_reject`, or cannot reach
  a t_max line in time even at full acceleration) is rejected: the maneuver is aborted for all.
* A maneuver that takes away a priority a CAV can no longer give up (it goes first in a zone it
  cannot stop before at `b_reject` any more, and the new set drops or reverses that pair) is
  rejected too; then the maneuver in force stays (its partner keeps its t_min) and the next cycle
  plans anew. Without this a CAV told to go and then to yield braked at b_max and stood in the
  entry of the zone its partner was driving through (inD heckstrasse, OPT at 100 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from coopcli.compiled import njit, vectorize


@dataclass(frozen=True)
class CAVParams:
    a_max: float = 2.0  # [m/s^2] acceleration limit (and IDM a)
    b: float = 2.0  # [m/s^2] IDM comfortable deceleration
    b_max: float = 7.0  # [m/s^2] braking limit (ISO 22179 ACC-like systems use much less; emergency here)
    b_reject: float = 4.0  # [m/s^2] a t_min line needing harder braking than this is rejected
    jerk_max: float = 10.0  # [m/s^3] |da/dt| limit (comfort bound of automated driving ~2-3, emergency ~10+)
    T: float = 1.0  # [s] time headway
    s0: float = 2.0  # [m] standstill gap
    stop_margin: float = 1.0  # [m] halt this far before a line
    critical_gap: float = 5.5  # [s] conservative: above the HDVs' mean of 5.0 s
    follow_up: float = 3.0  # [s]
    a_reach: float = 1.5  # [m/s^2] acceleration assumed for its own time to reach the stop line
    t_max_slack: float = 0.5  # [s] tolerance before a t_max is called infeasible

    def __post_init__(self) -> None:
        if not (self.a_max > 0 and self.b > 0 and self.b_max >= self.b_reject > 0 and self.jerk_max > 0):
            raise ValueError("CAVParams needs a_max, b, jerk_max > 0 and b_max >= b_reject > 0")
        if self.follow_up > self.critical_gap:
            raise ValueError("follow_up must not exceed critical_gap")


def earliest_time(d: float, v: float, a: float, v_cap: float) -> float:
    """THE earliest arrival [s]: the shortest time to cover d [m] (negative: 0) from speed v [m/s]
    accelerating at a [m/s^2] up to v_cap [m/s] (scalars; compiled into the step)."""
    d = max(d, 0.0)
    v_cap = max(v_cap, v)
    d_acc = (v_cap * v_cap - v * v) / (2.0 * a)
    if d <= d_acc:
        return (np.sqrt(v * v + 2.0 * a * d) - v) / a
    return (v_cap - v) / a + (d - d_acc) / max(v_cap, 1e-6)


earliest_time_jit = njit(cache=True, inline="always")(earliest_time)
# the same function over broadcast arrays (a compiled ufunc)
earliest_arrival = vectorize(cache=True)(earliest_time)


def cannot_meet(b_reject: float, a_max: float, t_max_slack: float, t: float, front: float, rear: float, v: float,
                v_cap: float, s_line: float, t_min: float, t_max: float) -> bool:
    """THE rejection test of one constraint row at time t [s] (scalars; compiled only, into `rejects`
    and `rejected_candidates`: it calls the compiled `earliest_time_jit`): a t_min row (s_line the stop line, t_max = inf) that the vehicle (front,
    rear [m], speed v [m/s]) is already past too early, or that it cannot stop before at b_reject
    [m/s^2] and would cross (braking so) before t_min; a t_max row (s_line the target line, t_min =
    -inf) whose line its rear cannot pass in time (+ t_max_slack) even accelerating at a_max up to
    v_cap [m/s]."""
    # finite as abs(x) < inf: numba's isfinite computes inf - inf, which raises the ufunc's invalid-value warning
    d = s_line - front
    if abs(t_min) < np.inf and t_min > t:
        if d < 0:
            return True
        braking = v * v / (2.0 * b_reject)
        disc = max(v * v - 2.0 * b_reject * max(d, 0.0), 0.0)
        t_cross = (v - np.sqrt(disc)) / b_reject
        if braking > d and t + t_cross < t_min:
            return True
    d_rear = s_line - rear
    if abs(t_max) < np.inf and d_rear > 0:
        return t + earliest_time_jit(d_rear, v, a_max, v_cap) > t_max + t_max_slack
    return False


cannot_meet_jit = njit(cache=True, inline="always")(cannot_meet)


def rejects(p: CAVParams, t: float, front: np.ndarray, rear: np.ndarray, v: np.ndarray, v_cap: np.ndarray,
            vehicle: np.ndarray, s_line: np.ndarray, t_min: np.ndarray, t_max: np.ndarray,
            hl: np.ndarray) -> np.ndarray:
    """(C,) bool: constraint row c cannot be met by its vehicle at time t [s] (`cannot_meet`).

    front, rear, v, v_cap (N,) per vehicle [m, m, m/s, m/s] (float64); vehicle, s_line, t_min, t_max
    (C,) rows (s_line: the stop line for t_min rows, the target line for t_max rows); hl (N,) half
    lengths (unused: front and rear carry them)."""
    return _rejects(p.b_reject, p.a_max, p.t_max_slack, t, front, rear, v, v_cap, vehicle, s_line, t_min, t_max)


@njit(cache=True)
def _rejects(b_reject, a_max, t_max_slack, t, front, rear, v, v_cap, vehicle, s_line, t_min, t_max):
    out = np.zeros(len(vehicle), dtype=np.bool_)
    for c in range(len(vehicle)):
        i = vehicle[c]
        out[c] = cannot_meet_jit(b_reject, a_max, t_max_slack, t, front[i], rear[i], v[i], v_cap[i], s_line[c],
                                 t_min[c], t_max[c])
    return out


@njit(cache=True)
def rejected_candidates(b_reject: float, a_max: float, t_max_slack: float, t: float, sets: np.ndarray,
                        live: np.ndarray, zone: np.ndarray, target_i: np.ndarray, stop_j: np.ndarray, s: np.ndarray,
                        v: np.ndarray, hl: np.ndarray, v_cap: np.ndarray, t_min: np.ndarray,
                        exit_t: np.ndarray) -> np.ndarray:
    """(B,) bool: a CAV of candidate b cannot meet a row of its constraints (`cannot_meet`) at t [s].
    Rows: per pair <i, j> of sets (B, N, N) and zone k they share ahead (live (N, N, Kp), zone index
    zone (N, N, Kp)), i's t_max = exit_t[b, i, z] at its target line target_i[i, j, k] and j's
    t_min[b, j, z] at its stop line stop_j[i, j, k]; s, v (B, N) [m, m/s] the states at t, hl (N,)
    half lengths, v_cap (N,) [m/s]; t_min, exit_t (B, N, Z) [s]."""
    b_n, n = sets.shape[0], sets.shape[1]
    kp = live.shape[2]
    out = np.zeros(b_n, dtype=np.bool_)
    for b in range(b_n):
        for i in range(n):
            for j in range(n):
                if out[b] or not sets[b, i, j]:
                    continue
                for k in range(kp):
                    if not live[i, j, k]:
                        continue
                    z = zone[i, j, k]
                    if cannot_meet_jit(b_reject, a_max, t_max_slack, t, s[b, i] + hl[i], s[b, i] - hl[i], v[b, i],
                                       v_cap[i], target_i[i, j, k], -np.inf, exit_t[b, i, z]) \
                            or cannot_meet_jit(b_reject, a_max, t_max_slack, t, s[b, j] + hl[j], s[b, j] - hl[j],
                                               v[b, j], v_cap[j], stop_j[i, j, k], t_min[b, j, z], np.inf):
                        out[b] = True
                        break
    return out


def jerk_limit(a_cmd: np.ndarray, a_prev: np.ndarray, p: CAVParams, dt: float) -> np.ndarray:
    """Acceleration within [-b_max, a_max] and within jerk_max * dt of the previous one."""
    da = p.jerk_max * dt
    return np.clip(np.clip(a_cmd, a_prev - da, a_prev + da), -p.b_max, p.a_max)


def revokes_commitment(p: CAVParams, front: np.ndarray, rear: np.ndarray, v: np.ndarray, i_stop: np.ndarray,
                       i_target: np.ndarray, conflict: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(N,) bool: CAV i held priority over j (old[i, j]) in a zone z where their routes conflict
    (conflict[i, j, z], true routes) that neither has left, i cannot stop before its stop line there
    at b_reject any more (or is past it), and the new set drops the pair (new[i, j] False).

    front, rear, v (..., N) [m, m, m/s] (a leading batch of candidate states broadcasts with new
    (..., N, N)); i_stop, i_target (N, Z) [m] each vehicle's own lines."""
    return lost_priorities(p, front, rear, v, i_stop, i_target, conflict, old, new).any(axis=-1)


def lost_priorities(p: CAVParams, front: np.ndarray, rear: np.ndarray, v: np.ndarray, i_stop: np.ndarray,
                    i_target: np.ndarray, conflict: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(..., N, N) bool: the pairs <i, j> of `revokes_commitment` (arguments as there). Compiled for
    the planners' and the simulator's shapes (front, rear, v (N,) or (B, N), old (N, N), new (N, N) or
    (B, N, N)); `lost_priorities_numpy` (any broadcast shapes) is the reference."""
    if not (old.ndim == 2 and conflict.ndim == 3 and front.ndim in (1, 2) and front.shape == rear.shape == v.shape
            and new.shape[-2:] == old.shape and new.ndim == front.ndim + 1
            and (new.ndim == 2 or new.shape[0] == front.shape[0])):
        return lost_priorities_numpy(p, front, rear, v, i_stop, i_target, conflict, old, new)
    if new.ndim == 2:
        return _lost_jit(p.b_reject, front[None], rear[None], v[None], i_stop, i_target, conflict, old, new[None])[0]
    return _lost_jit(p.b_reject, front, rear, v, i_stop, i_target, conflict, old, new)


@njit(cache=True)
def _lost_jit(b_reject, front, rear, v, i_stop, i_target, conflict, old, new):
    """`lost_priorities` of front, rear, v (B, N), old (N, N), new (B, N, N) -> (B, N, N)."""
    b_n, n = front.shape
    n_z = conflict.shape[2]
    den = 2.0 * b_reject
    out = np.zeros((b_n, n, n), dtype=np.bool_)
    for b in range(b_n):
        for i in range(n):
            for j in range(n):
                if not old[i, j] or new[b, i, j]:
                    continue
                for z in range(n_z):
                    # i committed to z (cannot stop before its stop line, not past its target) and j not out of it
                    if conflict[i, j, z] and rear[b, j] <= i_target[j, z] and rear[b, i] <= i_target[i, z] \
                            and v[b, i] * v[b, i] / den > i_stop[i, z] - front[b, i]:
                        out[b, i, j] = True
                        break
    return out


def lost_priorities_numpy(p: CAVParams, front: np.ndarray, rear: np.ndarray, v: np.ndarray, i_stop: np.ndarray,
                          i_target: np.ndarray, conflict: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """`lost_priorities` as array expressions over any broadcast shapes (the reference)."""
    dropped = old & ~new  # (..., N, N) pairs taken away
    if not dropped.any():  # nothing taken away, nothing lost (the common case: the set keeps its pairs)
        lead = np.broadcast_shapes(front.shape[:-1], rear.shape[:-1], v.shape[:-1])
        return np.zeros(np.broadcast_shapes(dropped.shape, conflict.shape[:-1], lead + (1, 1)), dtype=bool)
    d = i_stop - front[..., :, None]  # (..., N, Z)
    committed = (v[..., :, None] ** 2 / (2.0 * p.b_reject) > d) & (rear[..., :, None] <= i_target)
    open_j = rear[..., :, None] <= i_target  # (..., N, Z): j has not left the zone
    # lost[..., i, j, z]: i's priority over j in z is taken away while i is committed to z
    lost = dropped[..., None] & conflict & committed[..., :, None, :] & open_j[..., None, :, :]
    return lost.any(axis=-1)
