"""HEUR: conflicting CAV pairs ordered by urgency (higher first), the one set predicted like FIFO's.

u_i comes from an urgency function `PlanningProblem -> (N,)` (default: the shipped MLP_urg,
`coopcli.planning.urgency`). Of each conflicting CAV pair the one with the higher urgency goes
first (ties: lower index), for pairs whose first vehicle arrives within `fifo_window` (the same
window as FIFO, so that HEUR with u = -arrival time is FIFO exactly). The set is predicted once:
its constraints need the predicted exit times (`planners.plan_single_set`, shared with FIFO:
pairs whose first vehicle does not leave the zone within the horizon are dropped and the rest
predicted again; a prediction still with a collision or an unfulfilled pair gives no maneuver
this cycle, `fallback`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from coopcli.planning.constraints import conflicting_cavs, nc_lists
from coopcli.planning.planners import PredictingPlanner, Steps, arrival_times, plan_single_set, warm_up_predict
from coopcli.planning.problem import PlannerConfig, PlanningProblem
from coopcli.planning.urgency import UrgencyFn, default_urgency


def order_by_urgency(problem: PlanningProblem, u: np.ndarray, window: float) -> np.ndarray:
    """P (N, N) bool: <i, j> for every conflicting CAV pair with u_i > u_j (ties: i < j) whose
    first vehicle's arrival time (`arrival_times`) is at most `window` [s]. A strict total order
    restricted to pairs, so P is acyclic."""
    conf = conflicting_cavs(problem.index, problem.state)
    arr = arrival_times(problem)
    u = np.asarray(u, dtype=float)
    ind = np.arange(len(u))
    # first[i, j]: i is more urgent than j (ties by index)
    first = (u[:, None] > u[None, :]) | ((u[:, None] == u[None, :]) & (ind[:, None] < ind[None, :]))
    return conf & first & (arr[:, None] <= window)


class HeurPlanner(PredictingPlanner):
    """Order conflicting CAV pairs by urgency u (higher first); `urgency` None: the shipped MLP_urg
    (read on first use)."""

    name = "heur"

    def __init__(self, config: PlannerConfig = PlannerConfig(), urgency: UrgencyFn | None = None) -> None:
        super().__init__(config)
        self._urgency = urgency

    @property
    def urgency(self) -> UrgencyFn:
        if self._urgency is None:
            self._urgency = default_urgency()
        return self._urgency

    def warm_up(self, problem: PlanningProblem) -> None:
        warm_up_predict(problem, self.config)

    def priority_set(self, problem: PlanningProblem) -> np.ndarray:
        """HEUR's set (N, N) bool for the problem (not predicted)."""
        return order_by_urgency(problem, self.urgency(problem), self.config.fifo_window)

    def steps(self, problem: PlanningProblem) -> Steps:
        st = replace(problem.state, nc=nc_lists(problem.index, problem.state))
        p = order_by_urgency(problem, self.urgency(problem), self.config.fifo_window)  # (reads no NC lists)
        return (yield from plan_single_set(problem, st, p, self.config))
