"""`predict_joined`: the `predict` calls of several independent scenes of one map in one roll.

Runs simulated together (`simulation.simulate.simulate_runs`) plan at the same instants, and each
planner cycle asks for a few small predictions; one roll per call pays the Python around the
compiled kernel once per call. Here the scenes of the calls are consecutive slot blocks of one
scene that never see each other (`exact.rollout_step(scenes=...)`: neighbour lists and the deadlock
breaker per block), and world b holds candidate b of every call (a call with fewer candidates
repeats its last one there; those rollouts are not read). Each call's rollouts are then scored on
their own (`rollout.scored`), so every Prediction is the one `predict` gives for the call alone,
bit for bit (tests/prediction/test_joined.py).

The step engine only (IDM + rule: the HDVs are driven by the step); calls with another driver are
predicted one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopcli.models.protocol import DriverModel
from coopcli.prediction.rollout import DT, HORIZON, KEEP_PREVIOUS_FOR, Prediction, driver_engine, predict, scored
from coopcli.scene.index import SceneIndex
from coopcli.scene.interactions import assumed_routes, pair_zones
from coopcli.scene.perception import step_tables
from coopcli.scene.state import SceneState
from coopcli.scene.world import WorldModel


@dataclass(frozen=True)
class PredictCall:
    """One `predict` call: B candidate sets (B, N, N) bool on the scene `state`, with the previous
    maneuver (`predict`'s previous_* arguments, None: none)."""

    state: SceneState
    sets: np.ndarray
    previous_set: np.ndarray | None = None
    previous_order: np.ndarray | None = None
    previous_t_min: np.ndarray | None = None
    previous_nc: np.ndarray | None = None


def predict_joined(idx: SceneIndex, calls: Sequence[PredictCall], driver: DriverModel, *, horizon: float = HORIZON,
                   dt: float = DT, keep_previous_for: float = KEEP_PREVIOUS_FOR,
                   world: WorldModel | None = None) -> list[Prediction]:
    """`predict` of every call (same map, driver, horizon, dt, keep_previous_for and world), the
    calls' scenes rolled out together (module docstring)."""
    world = world or WorldModel()
    alone = [k for k, c in enumerate(calls) if len(c.sets) == 0]
    if len(calls) - len(alone) < 2 or driver_engine(driver) != "step":
        alone = list(range(len(calls)))
    out: list[Prediction | None] = [None] * len(calls)
    for k in alone:
        c = calls[k]
        out[k] = predict(idx, c.state, c.sets, driver, horizon=horizon, dt=dt, keep_previous_for=keep_previous_for,
                         previous_set=c.previous_set, previous_order=c.previous_order,
                         previous_t_min=c.previous_t_min, previous_nc=c.previous_nc, world=world)
    together = [k for k in range(len(calls)) if out[k] is None]
    if together:
        for k, p in zip(together, _joined(idx, [calls[k] for k in together], driver, horizon, dt, keep_previous_for,
                                          world)):
            out[k] = p
    return out  # type: ignore[return-value]


def _joined(idx: SceneIndex, calls: Sequence[PredictCall], driver: DriverModel, horizon: float, dt: float,
            keep: float, world: WorldModel) -> list[Prediction]:
    from coopcli.prediction.exact import rollout_step

    if not (horizon > 0 and dt > 0 and keep >= 0):
        raise ValueError("horizon and dt must be > 0, keep_previous_for >= 0")
    for c in calls:
        n_c = c.state.n
        if c.sets.ndim != 3 or c.sets.shape[1:] != (n_c, n_c):
            raise ValueError(f"candidate_sets must be (B, {n_c}, {n_c}), got {c.sets.shape}")
    n_t = int(round(horizon / dt))
    n_keep = int(round(keep / dt))
    n_z = step_tables(idx).own_stop.shape[1]
    sizes = [c.state.n for c in calls]
    lo = np.cumsum([0] + sizes)
    blocks = [slice(int(a), int(b)) for a, b in zip(lo[:-1], lo[1:])]
    n, b_n = int(lo[-1]), max(len(c.sets) for c in calls)
    st = joined_state([c.state for c in calls])
    cand = np.zeros((b_n, n, n), dtype=bool)
    prev = np.zeros((n, n), dtype=bool)
    prev_nc = np.zeros((n, n), dtype=bool)
    t_min = np.full((n, n_z), -np.inf)
    for c, blk in zip(calls, blocks):
        sets = np.asarray(c.sets, dtype=bool)
        cand[:, blk, blk] = sets[np.minimum(np.arange(b_n), len(sets) - 1)]
        if c.previous_set is not None:
            prev[blk, blk] = c.previous_set
        prev_nc[blk, blk] = c.state.nc if c.previous_nc is None else c.previous_nc
        if c.previous_t_min is not None:
            t_min[blk] = c.previous_t_min
    route, s0 = assumed_routes(idx, st)
    s_o, v_o, vm_o, a_o, t_used = rollout_step(idx, st, route, s0, None, driver, cand, prev, t_min, prev_nc, world,
                                               n_t, n_keep, dt, scenes=blocks)
    t = np.arange(n_t + 1) * dt
    out = []
    for c, blk in zip(calls, blocks):
        k = len(c.sets)
        r = route[blk]
        pz_zone, pz_valid = pair_zones(idx, c.state, r)
        out.append(scored(idx, c.state, r, pz_zone, pz_valid, np.asarray(c.sets, dtype=bool), t, s_o[:, blk, :k],
                          v_o[:, blk, :k], vm_o[:, blk, :k], a_o[:, blk, :k], c.previous_order, t_used[:k, blk], True,
                          world))
    return out


def joined_state(states: Sequence[SceneState]) -> SceneState:
    """The scenes as consecutive slot blocks of one SceneState (NC lists block-diagonal)."""
    n = sum(s.n for s in states)
    nc = np.zeros((n, n), dtype=bool)
    lo = 0
    for s in states:
        nc[lo:lo + s.n, lo:lo + s.n] = s.nc
        lo += s.n

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(s, name) for s in states])

    return SceneState(route=cat("route"), s=cat("s"), v=cat("v"), a=cat("a"), length=cat("length"),
                      width=cat("width"), is_cav=cat("is_cav"), t_slow=cat("t_slow"),
                      candidate_routes=cat("candidate_routes"), nc=nc, valid=cat("valid"))
