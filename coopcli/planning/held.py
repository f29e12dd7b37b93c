"""`HoldPlanner`: plan with another planner until a time, then hold that plan (consistency checks:
the simulation of a held plan against its prediction, `bench/consistency.py` and its test)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from coopcli.planning.problem import Constraints, Plan, Planner, PlanningProblem


class HoldPlanner(Planner):
    """Plans with `inner` until t_hold [s]; from then on sends the plan chosen at t_hold every cycle
    (rows and pairs of a slot whose vehicle was reinserted are dropped). Keeps the problem."""

    def __init__(self, inner: Planner, t_hold: float) -> None:
        super().__init__(inner.config)
        self.inner, self.t_hold, self.name = inner, t_hold, inner.name
        self.held: Plan | None = None
        self.problem: PlanningProblem | None = None
        self._s: np.ndarray | None = None
        self._gone: np.ndarray | None = None

    def warm_up(self, problem: PlanningProblem) -> None:
        self.inner.warm_up(problem)
        self.inner._warm = True

    def _plan(self, problem: PlanningProblem) -> Plan:
        if problem.t < self.t_hold - 1e-9:
            return self.inner.plan(problem)
        s = problem.state.s
        if self.held is None:
            self.problem, self.held = problem, self.inner.plan(problem)
            self._gone = np.zeros(len(s), dtype=bool)
        else:
            self._gone |= (s < self._s - 1.0) | ~problem.state.valid
        self._s = s.copy()
        p, g = self.held, self._gone
        keep = ~g[p.constraints.vehicle] & ~g[p.constraints.partner]
        c = p.constraints
        cons = Constraints(*(getattr(c, f)[keep] for f in ("vehicle", "zone", "partner", "s", "t_min", "t_max")))
        alive = ~g[:, None] & ~g[None, :]
        return replace(p, priority=p.priority & alive, nc=p.nc & alive, constraints=cons)
