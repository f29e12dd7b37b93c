"""The planner contract: `PlanningProblem` -> `Plan`, timed by the `Planner` base class.

A plan is a priority set P (N, N) bool (P[i, j]: CAV i goes before CAV j), sent to the CAVs as
space-time constraints, one row per (vehicle, zone): the yielding CAV gets `t_min` at its stop line,
the prioritized CAV `t_max` at its target line, both the prioritized CAV's predicted exit time of
the zone. Unbounded sides are -inf / +inf (a bound, not a missing value: comparisons stay correct).
Times are absolute [s] (the problem's clock).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver, DriverModel
from coopcli.prediction.cost import SWITCH_COST, T_SLOW_SCALE
from coopcli.prediction.rollout import DT, HORIZON, KEEP_PREVIOUS_FOR
from coopcli.scene.world import WorldModel
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState

CYCLE_BUDGET = 0.2  # [s] planner cycle (5 Hz, DESIGN.md); a slower cycle overruns


@dataclass(frozen=True)
class PlannerConfig:
    """Every planner constant (DESIGN.md defaults)."""

    horizon: float = HORIZON  # [s] prediction horizon
    dt: float = DT  # [s] prediction step
    keep_previous_for: float = KEEP_PREVIOUS_FOR  # [s] the previous best set applies this long in each prediction
    switching_cost: float = SWITCH_COST  # [s] per ordered pair of the new crossing order not in the previous one
    weight_time: float = T_SLOW_SCALE  # [s] w_i = 1 + t_slow_i / weight_time
    candidate_cap: int = 100  # predictions per cycle at most (the deterministic budget)
    fifo_window: float = 6.0  # [s] FIFO orders a pair only when the first arrives within this time
    # (half the horizon: a full order of every pair in the scene is rarely fulfillable in 12 s)
    stop_penalty: float = 0.0  # [s] cost per vehicle predicted to fall below 1 km/h in the horizon (0: the paper)
    realtime: bool = False  # OPT's wall-clock anytime rule: a cycle over CYCLE_BUDGET keeps the maneuver
    # in force (`coop simulate --realtime`)
    budget_predictions: int | None = None  # OPT's deterministic anytime rule: a cycle that needs more
    # predictions keeps the maneuver in force (None: off; calibration in docs/planners.md, "Anytime rule")
    fallback: str = "keep"  # what OPT sends over budget: "keep" (the maneuver in force) | "heur" (HEUR's set)

    def __post_init__(self) -> None:
        if not (self.horizon > 0 and self.dt > 0 and self.dt <= self.horizon):
            raise ValueError("PlannerConfig needs 0 < dt <= horizon")
        if self.keep_previous_for < 0 or self.switching_cost < 0 or not self.weight_time > 0:
            raise ValueError("keep_previous_for and switching_cost must be >= 0, weight_time > 0")
        if not self.stop_penalty >= 0:
            raise ValueError("stop_penalty must be >= 0")
        if not self.fifo_window > 0:
            raise ValueError("fifo_window must be > 0")
        if self.candidate_cap < 1:
            raise ValueError("candidate_cap must be >= 1")
        if self.budget_predictions is not None and self.budget_predictions < 1:
            raise ValueError(f"budget_predictions must be >= 1, got {self.budget_predictions}")
        if self.fallback not in ("keep", "heur"):
            raise ValueError(f"fallback must be keep or heur, got {self.fallback!r}")


def default_prediction_driver() -> DriverModel:
    """The planner's prediction model when none is given: IDM + rule gap acceptance (models/ defaults)."""
    return Driver(IDM(), RuleGapAcceptance())


@dataclass(frozen=True)
class Constraints:
    """Space-time constraints, one row each (C,): vehicle, zone, partner (int: the other CAV of the
    pair), s [m] (the line on the vehicle's route, centre-frame arc length of the stop line for t_min
    rows and of the target line for t_max rows), t_min, t_max [s] absolute (-inf / +inf: unbounded)."""

    vehicle: np.ndarray
    zone: np.ndarray
    partner: np.ndarray
    s: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray

    @staticmethod
    def empty() -> Constraints:
        return _NO_CONSTRAINTS  # (arrays of size 0 hold nothing to change: one instance serves every plan)

    def __len__(self) -> int:
        return len(self.vehicle)

    def rows(self) -> list[tuple[int, int, float, float, float]]:
        """As a list of (vehicle, zone, s, t_min, t_max)."""
        return [(int(a), int(b), float(c), float(d), float(e))
                for a, b, c, d, e in zip(self.vehicle, self.zone, self.s, self.t_min, self.t_max)]


_NO_CONSTRAINTS = Constraints(*(np.zeros(0, dtype=d) for d in (np.intp, np.intp, np.intp, float, float, float)))


@dataclass(frozen=True)
class Plan:
    """priority (N, N) bool; constraints; nc (N, N) bool (nc[i, j]: CAV j is on CAV i's NC list);
    order (N, N) bool: predicted crossing order O(P) (i enters a shared zone before j), empty when
    nothing was predicted; t [s] the problem's time; run_ms the measured wall time of `plan` [ms];
    predictions: how many candidate sets were predicted; fallback: the chosen set was dropped
    (collision or unfulfilled) and no maneuver is sent this cycle."""

    priority: np.ndarray
    constraints: Constraints
    nc: np.ndarray
    order: np.ndarray
    t: float = 0.0
    run_ms: float = 0.0
    predictions: int = 0
    fallback: bool = False

    @property
    def n(self) -> int:
        return self.priority.shape[0]

    @staticmethod
    def empty(n: int, t: float = 0.0, nc: np.ndarray | None = None) -> Plan:
        z = np.zeros((n, n), dtype=bool)
        return Plan(z, Constraints.empty(), z.copy() if nc is None else nc, z.copy(), t=t)

    def timed(self, t: float, run_ms: float) -> Plan:
        """The plan with its problem's time t [s] and run time [ms] (`dataclasses.replace` costs ~10 us
        a call: it is made for every run's every cycle)."""
        return Plan(self.priority, self.constraints, self.nc, self.order, t, run_ms, self.predictions, self.fallback)


@dataclass(frozen=True)
class PlanningProblem:
    """What the edge server sees at time t [s]: the scene (HDVs with unknown routes: their
    candidate_routes hold every route of their lane), its index, the previous plan (None at start
    or after an abort), the model it predicts HDVs with and the world its CAVs live in (`world`:
    their controller, predicted exactly)."""

    index: SceneIndex
    state: SceneState
    t: float
    previous: Plan | None = None
    driver: DriverModel = field(default_factory=default_prediction_driver)
    world: WorldModel = WorldModel()  # the CAVs' controller and the world's rules (predicted exactly)


class Planner(ABC):
    """Base class: `plan` times `_plan` and records the run time in the returned Plan."""

    name: str = "base"
    options: tuple[str, ...] = ()  # flags a planner name may add: `opt+complete` (`make_planner`)

    def __init__(self, config: PlannerConfig = PlannerConfig()) -> None:
        self.config = config
        self._warm = False

    @classmethod
    def with_options(cls, config: PlannerConfig, options: frozenset[str]) -> Planner:
        """The planner with the flags of its name (planners without `options` take none)."""
        if options:
            raise ValueError(f"planner {cls.name!r} takes no options, got {'+'.join(sorted(options))}")
        return cls(config)

    def warm_up(self, problem: PlanningProblem) -> None:
        """Called once, untimed, before the first timed `plan` (default: nothing). Planners that
        predict run one prediction here, so a compiled rollout kernel's first-call compilation
        (seconds without numba's disk cache) is not measured as a cycle."""

    def warm(self, problem: PlanningProblem) -> None:
        """`warm_up` on the first call only."""
        if not self._warm:
            self._warm = True
            self.warm_up(problem)  # untimed: JIT compilation / cache loading is not planning time

    def plan(self, problem: PlanningProblem) -> Plan:
        self.warm(problem)
        t0 = time.perf_counter()
        p = self._plan(problem)
        return p.timed(problem.t, (time.perf_counter() - t0) * 1e3)

    @abstractmethod
    def _plan(self, problem: PlanningProblem) -> Plan: ...
