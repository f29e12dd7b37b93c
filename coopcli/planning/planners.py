"""The planners `none`, `nc` and `fifo`, and the `PLANNERS` registry (`coopcli.planning` adds `heur` and
`opt` to it: they import this module's helpers, so this module cannot import them)."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Generator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from coopcli.planning.constraints import (
    committed_pairs,
    conflicting_cavs,
    constraints_of,
    nc_lists,
    rejected_sets,
    scene_pairs,
    with_committed,
)
from coopcli.planning.problem import Constraints, Plan, Planner, PlannerConfig, PlanningProblem
from coopcli.prediction.cost import predicted_stops, switching_cost, time_loss, weights
from coopcli.prediction.joined import PredictCall, predict_joined
from coopcli.prediction.rollout import Prediction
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
    return (idx.next_stop(st.route, front) - front) / np.maximum(st.v, U_V_FLOOR)


def plan_cost(pred: Prediction, problem: PlanningProblem, config: PlannerConfig,
              previous_order: np.ndarray | None) -> np.ndarray:
    """(B,) [s] time loss with the config's weight time plus its switching cost plus
    `stop_penalty` per vehicle predicted to stop (below 1 km/h) within the horizon; pred: a
    prediction of the problem's scene (its vehicles valid as there)."""
    st = problem.state
    w = weights(st.t_slow, config.weight_time)
    if np.array_equal(w, pred.weights):  # the weights the prediction's own time loss has (weight_time 10 s)
        loss = pred.time_loss.copy()
    else:
        loss = time_loss(pred.v, pred.v_max, w, float(pred.t[1] - pred.t[0]), st.valid)
    if config.stop_penalty > 0:
        loss = loss + config.stop_penalty * predicted_stops(pred.v, st.valid)
    if previous_order is None:
        return loss
    return loss + switching_cost(pred.order, previous_order, config.switching_cost)


@dataclass(frozen=True)
class Ask:
    """A prediction a planner cycle needs: the candidate sets (B, N, N) bool on `state` (the problem's
    scene with its NC lists filled), at the config's horizon, dt and keep_previous_for."""

    problem: PlanningProblem
    sets: np.ndarray
    config: PlannerConfig
    state: SceneState


Steps = Generator[Ask, Prediction, Plan]  # a planner cycle: yields each Ask, receives its prediction, returns the plan


def answered(steps: Steps) -> Plan:
    """The plan of a cycle alone: each Ask predicted as it comes (`predict_sets`)."""
    try:
        ask = next(steps)
        while True:
            ask = steps.send(predict_sets(ask.problem, ask.sets, ask.config, ask.state))
    except StopIteration as done:
        return done.value


class PredictingPlanner(Planner):
    """A planner whose cycle asks for predictions: `steps` is the cycle as a generator of `Ask`s, so
    the cycles of several runs at one instant can be predicted together (`planning.together`);
    `plan` answers each Ask alone. joinable: the cycle's choices do not read the clock (a realtime
    budget does), so its asks may wait for other runs'."""

    @property
    def joinable(self) -> bool:
        return True

    def _plan(self, problem: PlanningProblem) -> Plan:
        return answered(self.steps(problem))

    @abstractmethod
    def steps(self, problem: PlanningProblem) -> Steps: ...


class FifoPlanner(PredictingPlanner):
    """First in, first out: of each conflicting CAV pair the one with the smaller arrival time u goes
    first (ties: lower index), for pairs whose first vehicle arrives within `fifo_window`. The single set is predicted for the constraints; pairs whose
    first vehicle is predicted not to leave the shared zone within the horizon are dropped and the
    rest predicted again (at most FIFO_PRUNE_ROUNDS times); a set whose prediction still collides
    or leaves a pair unfulfilled falls back to no maneuver this cycle."""

    name = "fifo"

    def warm_up(self, problem: PlanningProblem) -> None:
        warm_up_predict(problem, self.config)

    def steps(self, problem: PlanningProblem) -> Steps:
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
        return (yield from plan_single_set(problem, st, p, cfg))


def predict_sets(problem: PlanningProblem, sets: np.ndarray, cfg: PlannerConfig, st: SceneState | None = None) -> Prediction:
    """The planners' one prediction call: candidate sets (B, N, N) on the problem's scene (st: the
    state with NC lists filled; default: computed), with the previous plan applied first."""
    if st is None:
        st = replace(problem.state, nc=nc_lists(problem.index, problem.state))
    return predict_asks([Ask(problem, sets, cfg, st)])[0]


def predict_asks(asks: Sequence[Ask]) -> list[Prediction]:
    """`predict_sets` of every ask; the asks of one set each whose problems share the index and the
    driver (the objects, as the runs of a batch do), the config's horizon, dt and keep_previous_for
    and the world are predicted together (`prediction.joined`: the same predictions as one by one)."""
    out: list[Prediction | None] = [None] * len(asks)
    groups: dict[tuple, list[int]] = {}
    for k, a in enumerate(asks):
        p, c = a.problem, a.config
        # asks of several sets go alone: joined, their candidates share worlds, and a candidate's
        # fixed-point passes roll the others' too (8 OPT runs on rdb3: 16.8 s alone, 36.7 s joined)
        alone = k if len(a.sets) > 1 else -1
        groups.setdefault((id(p.index), id(p.driver), c.horizon, c.dt, c.keep_previous_for, p.world, alone),
                          []).append(k)
    for ks in groups.values():
        a0 = asks[ks[0]]
        p0, c0 = a0.problem, a0.config
        preds = predict_joined(p0.index, [_call(asks[k]) for k in ks], p0.driver, horizon=c0.horizon, dt=c0.dt,
                               keep_previous_for=c0.keep_previous_for, world=p0.world)
        for k, pred in zip(ks, preds):
            out[k] = _checked(asks[k], pred)
    return out  # type: ignore[return-value]


def _call(ask: Ask) -> PredictCall:
    """The prediction call of an ask: its sets on its state, after the previous plan of its problem."""
    problem, st = ask.problem, ask.state
    prev = problem.previous
    if prev is None:
        return PredictCall(st, ask.sets)
    c = prev.constraints
    prev_t_min = t_min_table(c.vehicle, c.zone, c.t_min, st.n, max(problem.index.n_zones, 1)) - problem.t
    return PredictCall(st, ask.sets, previous_set=prev.priority, previous_order=prev.order, previous_t_min=prev_t_min,
                       previous_nc=prev.nc)


def _checked(ask: Ask, pred: Prediction) -> Prediction:
    """pred with the sets a CAV would reject on receipt made infeasible (the simulator aborts them for all)."""
    problem, cfg, prev = ask.problem, ask.config, ask.problem.previous
    rej = rejected_sets(problem.index, ask.state, ask.sets, pred, problem.world.cav,
                        int(round(cfg.keep_previous_for / cfg.dt)), cfg.dt, None if prev is None else prev.priority)
    return replace(pred, feasible=pred.feasible & ~rej) if rej.any() else pred


def predict_plan(problem: PlanningProblem, p: np.ndarray, cfg: PlannerConfig) -> Prediction:
    """The prediction of one priority set p (N, N) exactly as a planner computes it (benches, tests)."""
    return predict_sets(problem, p[None], cfg)


def warm_up_predict(problem: PlanningProblem, cfg: PlannerConfig) -> None:
    """One untimed prediction of the empty set (loads or compiles the rollout kernels)."""
    st = problem.state
    predict_sets(replace(problem, previous=None), np.zeros((1, st.n, st.n), dtype=bool), cfg)


def plan_single_set(problem: PlanningProblem, st: SceneState, p: np.ndarray, cfg: PlannerConfig) -> Steps:
    """Predict one priority set p (N, N) on st (NC lists filled) and turn it into a plan (FIFO, HEUR).
    An empty set costs no prediction. Pairs whose first vehicle is predicted not to leave the shared
    zone within the horizon cannot be fulfilled and order nothing yet: they are dropped and the rest
    is predicted again (at most FIFO_PRUNE_ROUNDS times); a set that is still infeasible gives no
    maneuver (fallback). A cycle's steps: yields each prediction it needs (`Ask`)."""
    idx, n = problem.index, st.n
    prev = problem.previous
    committed = committed_pairs(idx, st, None if prev is None else prev.priority, problem.world.cav)
    p = with_committed(p, committed)
    if not p.any():
        return Plan.empty(n, nc=st.nc)
    nc = st.nc
    n_pred = 0
    for _ in range(FIFO_PRUNE_ROUNDS + 1):
        pred = yield Ask(problem, p[None], cfg, st)
        n_pred += 1
        if pred.feasible[0]:
            cons = constraints_of(idx, st, p, pred, 0, problem.t)
            return Plan(priority=p, constraints=cons, nc=nc, order=pred.order[0], predictions=n_pred)
        # a pair whose first vehicle does not leave the shared zone within the horizon cannot be
        # fulfilled and orders nothing yet: drop it and predict the rest once more
        sp = scene_pairs(idx, st)
        ex = pred.zone_exit_t[0][np.arange(n)[:, None, None], sp.zone]  # (N, N, Kp) exit of i
        late = np.any(sp.live & ~np.isfinite(ex), axis=-1) & p & ~committed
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
