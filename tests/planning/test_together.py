"""`plan_together`: the cycles of several runs at one instant give the plans each makes alone."""

from __future__ import annotations

import numpy as np
import pytest

import coopcli.planning.planners as planners_module
from coopcli.planning.planners import make_planner
from coopcli.planning.problem import PlanningProblem, default_prediction_driver
from coopcli.planning.together import plan_together
from tests.planning.test_opt_heur import _scene

SCENES = [("t-junction", 1, 1.0), ("t-junction", 2, 0.6), ("t-junction", 3, 1.0), ("t-junction", 4, 0.8)]


def _same_plan(a, b) -> None:
    for f in ("priority", "nc", "order"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    for f in ("vehicle", "zone", "partner", "s", "t_min", "t_max"):
        assert np.array_equal(getattr(a.constraints, f), getattr(b.constraints, f)), f
    assert (a.predictions, a.fallback) == (b.predictions, b.fallback)


@pytest.mark.parametrize("names", [("fifo",) * 4, ("fifo", "heur", "opt", "nc")])
def test_plans_made_together_are_the_plans_made_alone(names, monkeypatch):
    """Three cycles per run, each with the run's previous plan; single-set asks of a round are
    predicted in one joined roll (counted), the others alone."""
    scenes = [_scene(*s) for s in SCENES]
    idx = scenes[0][0]  # one map index and one driver, shared as by the runs of a batch
    driver = default_prediction_driver()
    problems = [PlanningProblem(index=idx, state=st, t=0.0, driver=driver) for _, st in scenes]
    alone, joint = [make_planner(n) for n in names], [make_planner(n) for n in names]
    rolls = []
    real = planners_module.predict_joined

    def counted(idx, calls, *a, **k):
        rolls.append(len(calls))
        return real(idx, calls, *a, **k)

    monkeypatch.setattr(planners_module, "predict_joined", counted)
    prev_a, prev_j = [None] * 4, [None] * 4
    for cycle in range(3):
        t = 0.2 * cycle
        pa = [pl.plan(PlanningProblem(index=p.index, state=p.state, t=t, previous=q, driver=driver)) for pl, p, q in zip(alone, problems, prev_a)]
        pj = plan_together(joint, [PlanningProblem(index=p.index, state=p.state, t=t, previous=q, driver=driver) for p, q in zip(problems, prev_j)])
        for a, j in zip(pa, pj):
            _same_plan(a, j)
            assert j.t == t and j.run_ms > 0
        prev_a, prev_j = pa, pj
    if names == ("fifo",) * 4:
        assert max(rolls) >= 2  # the runs' single-set asks shared a roll
