"""The planners `none`, `nc` and `fifo`, and the `PLANNERS` registry (`coopcli.planning` adds `heur` and
`opt` to it: they import this module's helpers, so this module cannot import them)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from coopcli.planning.constraints import (
    committed_pairs,
    conflicting_cavs,
    constraints_of,
    live_pair_zones,
    nc_lists,
    rejected_sets,
    with_committed,
)
from coopcli.planning.problem import Constraints, Plan, Planner, PlannerConfig, PlanningProblem
from coopcli.prediction.cost import predicted_stops, time_loss
from coopcli.prediction.rollout import Prediction, predict
from coopcli.scene.state import SceneState
from coopcli.scene.world import t_min_table

U_V_FLOOR = 0.1  # [m/s] arrival time u = d_stop / max(v, U_V_FLOOR) (DESIGN.md)
FIFO_PRUNE_ROUNDS = 2  # re-predictions after dropping pairs whose first vehicle does not leave in the horizon


class NonePlanner(Planner):
    """No cooperation: no priority set, no constraints, empty NC lists."""

    name = "none"

    def _plan(self, problem: PlanningProblem) -> Plan:
        return Plan.empty(problem.state.n)


class NCPlanner(Planner):
    """Only NC lists: CAV j is on CAV i's list when their routes do not conflict in any zone both have ahead."""

    name = "nc"

    def _plan(self, problem: PlanningProblem) -> Plan:
        return Plan.empty(problem.state.n, nc=nc_lists(problem.index, problem.state))


def arrival_times(problem: PlanningProblem) -> np.ndarray:
    """u (N,) [s]: signed distance of the front bumper to the stop line of the next zone on the
    route (negative inside it, so the vehicle further in comes first) over max(v, 0.1 m/s); +inf
    where no zone is ahead."""
    idx, st = problem.index, problem.state
    front = st.s + 0.5 * st.length
    r = st.route
    ahead = idx.rz_valid[r] & (idx.rz_target[r] > front[:, None])
    d = np.where(ahead, idx.rz_stop[r] - front[:, None], np.inf).min(axis=1)
    return d / np.maximum(st.v, U_V_FLOOR)


def plan_cost(pred: Prediction, problem: PlanningProblem, config: PlannerConfig,
              previous_order: np.ndarray | None) -> np.ndarray:
    """(B,) [s] time loss with the config's weight time plus its switching cost plus
    `stop_penalty` per vehicle predicted to stop (below 1 km/h) within the horizon; pred: a
    prediction of the problem's scene (its vehicles valid as there)."""
    st = problem.state
    w = 1.0 + st.t_slow / config.weight_time
    if np.array_equal(w, pred.weights):  # the weights the prediction's own time loss has (weight_time 10 s)
        loss = pred.time_loss.copy()
    else:
        loss = time_loss(pred.v, pred.v_max, w, float(pred.t[1] - pred.t[0]), st.valid)
    if config.stop_penalty > 0:
        loss = loss + config.stop_penalty * predicted_stops(pred.v, st.valid)
    if previous_order is None:
        return loss
    return loss + config.switching_cost * np.sum(pred.order & ~previous_order[None], axis=(1, 2))


class FifoPlanner(Planner):
    """First in, first out: of each conflicting CAV pair the one with the smaller arrival time u goes
    first (ties: lower index), for pairs whose first vehicle arrives within `fifo_window`. The single set is predicted for the constraints; pairs whose
    first vehicle is predicted not to leave the shared zone within the horizon are dropped and the
    rest predicted again (at most FIFO_PRUNE_ROUNDS times); a set whose prediction still collides
    or leaves a pair unfulfilled falls back to no maneuver this cycle."""

    name = "fifo"

    def warm_up(self, problem: PlanningProblem) -> None:
        warm_up_predict(problem, self.config)

    def _plan(self, problem: PlanningProblem) -> Plan:
        idx, st, cfg = problem.index, problem.state, self.config
        nc = nc_lists(idx, st)
        st = replace(st, nc=nc)
        conf = conflicting_cavs(idx, st)
        u = arrival_times(problem)
        n = st.n
        ind = np.arange(n)
        # first[i, j]: i arrives before j (ties by index), a strict total order, so P is acyclic
        first = (u[:, None] < u[None, :]) | ((u[:, None] == u[None, :]) & (ind[:, None] < ind[None, :]))
        p = conf & first & (u[:, None] <= cfg.fifo_window)
        if not p.any():
            return Plan.empty(n, nc=nc)
        return plan_single_set(problem, st, p, cfg)


def predict_sets(problem: PlanningProblem, sets: np.ndarray, cfg: PlannerConfig, st: SceneState | None = None) -> Prediction:
    """The planners' one prediction call: candidate sets (B, N, N) on the problem's scene (st: the
    state with NC lists filled; default: computed), with the previous plan applied first."""
    if st is None:
        st = replace(problem.state, nc=nc_lists(problem.index, problem.state))
    prev = problem.previous
    prev_t_min = None
    if prev is not None:
        c = prev.constraints
        n_z = max(problem.index.n_zones, 1)
        prev_t_min = t_min_table(c.vehicle, c.zone, c.t_min, st.n, n_z) - problem.t
    pred = predict(problem.index, st, sets, problem.driver, horizon=cfg.horizon, dt=cfg.dt,
                   keep_previous_for=cfg.keep_previous_for,
                   previous_set=None if prev is None else prev.priority,
                   previous_order=None if prev is None else prev.order,
                   previous_t_min=prev_t_min, previous_nc=None if prev is None else prev.nc, world=problem.world)
    # a set a CAV would reject on receipt is no maneuver (the simulator aborts it for all)
    rej = rejected_sets(problem.index, st, sets, pred, problem.world.cav, int(round(cfg.keep_previous_for / cfg.dt)),
                        cfg.dt, None if prev is None else prev.priority)
    return replace(pred, feasible=pred.feasible & ~rej) if rej.any() else pred


def predict_plan(problem: PlanningProblem, p: np.ndarray, cfg: PlannerConfig) -> Prediction:
    """The prediction of one priority set p (N, N) exactly as a planner computes it (benches, tests)."""
    return predict_sets(problem, p[None], cfg)


def warm_up_predict(problem: PlanningProblem, cfg: PlannerConfig) -> None:
    """One untimed prediction of the empty set (loads or compiles the rollout kernels)."""
    st = problem.state
    predict_sets(replace(problem, previous=None), np.zeros((1, st.n, st.n), dtype=bool), cfg)


def plan_single_set(problem: PlanningProblem, st: SceneState, p: np.ndarray, cfg: PlannerConfig) -> Plan:
    """Predict one priority set p (N, N) on st (NC lists filled) and turn it into a plan (FIFO, HEUR).
    An empty set costs no prediction. Pairs whose first vehicle is predicted not to leave the shared
    zone within the horizon cannot be fulfilled and order nothing yet: they are dropped and the rest
    is predicted again (at most FIFO_PRUNE_ROUNDS times); a set that is still infeasible gives no
    maneuver (fallback)."""
    idx, n = problem.index, st.n
    prev = problem.previous
    committed = committed_pairs(idx, st, None if prev is None else prev.priority, problem.world.cav)
    p = with_committed(p, committed)
    if not p.any():
        return Plan.empty(n, nc=st.nc)
    nc = st.nc
    live = live_pair_zones(idx, st)
    zone = idx.rp_zone[st.route[:, None], st.route[None, :]]  # (N, N, Kp)
    n_pred = 0
    for _ in range(FIFO_PRUNE_ROUNDS + 1):
        pred = predict_sets(problem, p[None], cfg, st)
        n_pred += 1
        if pred.feasible[0]:
            cons = constraints_of(idx, st, p, pred, 0, problem.t)
            return Plan(priority=p, constraints=cons, nc=nc, order=pred.order[0], predictions=n_pred)
        # a pair whose first vehicle does not leave the shared zone within the horizon cannot be
        # fulfilled and orders nothing yet: drop it and predict the rest once more
        ex = pred.zone_exit_t[0][np.arange(n)[:, None, None], zone]  # (N, N, Kp) exit of i
        late = np.any(live & ~np.isfinite(ex), axis=-1) & p & ~committed
        if not late.any():
            break
        p = p & ~late
        if not p.any():
            return Plan.empty(n, nc=nc)
    z = np.zeros((n, n), dtype=bool)
    return Plan(priority=z, constraints=Constraints.empty(), nc=nc, order=z.copy(), predictions=n_pred,
                fallback=True)


PLANNERS: dict[str, type[Planner]] = {"none": NonePlanner, "nc": NCPlanner, "fifo": FifoPlanner}


def split_planner_name(name: str) -> tuple[str, frozenset[str]]:
    """'opt+complete+cut' -> ('opt', {'complete', 'cut'}): a registered planner and the flags of its
    `options` (ValueError for an unknown planner or flag)."""
    base, *flags = name.split("+")
    if base not in PLANNERS:
        raise ValueError(f"unknown planner {base!r}; known: {', '.join(sorted(PLANNERS))}")
    known = PLANNERS[base].options
    bad = [f for f in flags if f not in known]
    if bad:
        what = f"known: {', '.join(known)}" if known else "it takes none"
        raise ValueError(f"unknown option(s) {', '.join(bad)!s} of planner {base!r} ({what})")
    return base, frozenset(flags)


def make_planner(name: str, config: PlannerConfig = PlannerConfig()) -> Planner:
    """The registered planner `name`, with the flags its name adds ('opt+complete'), and `config`
    (ValueError for an unknown name or flag)."""
    base, flags = split_planner_name(name)
    return PLANNERS[base].with_options(config, flags)
