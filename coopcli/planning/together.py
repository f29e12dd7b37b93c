"""`plan_together`: the planner cycles of several independent runs at one instant, their predictions joined.

Runs simulated together (`simulation.simulate.simulate_runs`) plan at the same instants. A planner
that predicts runs its cycle as a generator of prediction asks (`planners.PredictingPlanner.steps`);
here every run's cycle advances to its next ask, the asks of a round are predicted together
(`planners.predict_asks`, one roll per map and config), and each cycle resumes with its own
prediction. So a batch of R runs pays the Python around the compiled roll once per round, not R
times, and every plan is the one the planner makes alone (tests/simulation/test_batch.py).

A cycle's run_ms is its own time plus its share of each joined prediction, in proportion to its
candidates x vehicles (the work it adds to the roll).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from coopcli.planning.planners import PredictingPlanner, predict_asks
from coopcli.planning.problem import Plan, Planner, PlanningProblem


def plan_together(planners: Sequence[Planner], problems: Sequence[PlanningProblem]) -> list[Plan]:
    """`planners[k].plan(problems[k])` for every k (each planner is one run's), the predictions of
    joinable planners made together (module docstring); the others plan alone."""
    plans: list[Plan | None] = [None] * len(planners)
    own = np.zeros(len(planners))  # [s] each cycle's time
    live = {}  # k -> (the cycle's generator, its pending ask)
    joined = []
    for k, (pl, pb) in enumerate(zip(planners, problems)):
        if not (isinstance(pl, PredictingPlanner) and pl.joinable):
            plans[k] = pl.plan(pb)
            continue
        joined.append(k)
        pl.warm(pb)
        t0 = time.perf_counter()
        steps = pl.steps(pb)
        try:
            live[k] = (steps, next(steps))
        except StopIteration as done:
            plans[k] = done.value
        own[k] += time.perf_counter() - t0
    while live:
        keys = list(live)
        asks = [live[k][1] for k in keys]
        t0 = time.perf_counter()
        preds = predict_asks(asks)
        work = np.array([len(a.sets) * a.state.n for a in asks], dtype=float)
        own[keys] += (time.perf_counter() - t0) * work / max(work.sum(), 1.0)
        for k, pred in zip(keys, preds):
            steps = live[k][0]
            t0 = time.perf_counter()
            try:
                live[k] = (steps, steps.send(pred))
            except StopIteration as done:
                plans[k] = done.value
                del live[k]
            own[k] += time.perf_counter() - t0
    for k in joined:
        plans[k] = plans[k].timed(problems[k].t, own[k] * 1e3)
    return plans  # type: ignore[return-value]
