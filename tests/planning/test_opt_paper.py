"""OPT as the paper defines it: its candidates are real and unique, at most `candidate_cap`
predictions per cycle counting re-predictions, the anytime rule by prediction count is the same on
any machine, and our improvements are flags of the planner name (opt+complete, opt+cut)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import coopcli.planning.opt as opt_module
import coopcli.planning.planners as planners_module
from coopcli.experiments.errors import SweepError
from coopcli.experiments.runner import check_planners
from coopcli.experiments.spec import SweepSpec, canonical_planner
from coopcli.map.scenario_io import load_scenario
from coopcli.planning.constraints import committed_pairs, conflicting_cavs, nc_lists
from coopcli.planning.opt import OptParams, OptPlanner, apply_change
from coopcli.planning.planners import make_planner
from coopcli.planning.problem import PlannerConfig, PlanningProblem
from coopcli.prediction.priority_sets import inconsistency
from coopcli.simulation.config import SimConfig
from coopcli.simulation.simulate import planner_config, simulate_run
from tests.conftest import REPO
from tests.planning.test_opt_heur import _reversal_scene, _scene

MAPS = ["main-road", "roundabout-4", "t-junction"]


def _second_cycle(planner: OptPlanner, name: str, seed: int = 1):
    """The problem of a planner's second cycle on a 20-vehicle scene (all CAVs), its conflicting
    pairs and committed pairs, after a first cycle that left a previous set and a ranking."""
    idx, st = _scene(name, seed, 1.0, n=20)
    st = replace(st, nc=nc_lists(idx, st))
    first = planner.plan(PlanningProblem(index=idx, state=st, t=0.0))
    problem = PlanningProblem(index=idx, state=st, t=0.2, previous=first)
    committed = committed_pairs(idx, st, first.priority, problem.world.cav)
    return problem, conflicting_cavs(idx, st), committed


@pytest.mark.parametrize("name, seed", [("main-road", 1), ("roundabout-4", 1), ("t-junction", 3)])
def test_paper_candidates_are_the_previous_set_the_empty_set_and_its_real_single_changes(name, seed):
    planner = OptPlanner(PlannerConfig(candidate_cap=1000), OptParams())  # every candidate fits
    problem, conf, committed = _second_cycle(planner, name, seed)  # seeds whose first plan has pairs
    c = planner.candidates(problem, conf, committed)
    base = problem.previous.priority & conf
    assert np.array_equal(c.sets[0], base)  # P*_{k-1} first
    assert c.empty_at == 1 and np.array_equal(c.sets[1], committed)  # then the empty set (plus committed pairs)
    assert all(why is None for why in inconsistency(c.sets, problem.state.is_cav, conf))
    assert len({s.tobytes() for s in c.sets}) == len(c)  # no duplicates
    for s, ch in zip(c.sets, c.changes):
        if ch is not None:  # a single change is exactly that change of P*_{k-1}
            assert np.array_equal(s, apply_change(base, ch))
    assert len(c) < 1000 and (base & ~committed).any()  # the scene has pairs to remove, all fit
    for i, j in zip(*np.nonzero(base & ~committed)):  # every removal is a real candidate (not FIFO's pair again)
        assert any(np.array_equal(s, apply_change(base, ("remove", i, j))) for s in c.sets)


def test_paper_candidates_combine_the_improving_changes_of_the_previous_cycle():
    planner = OptPlanner(PlannerConfig(), OptParams())
    problem, conf, committed = _second_cycle(planner, "main-road")
    singles = [ch for ch in planner.candidates(problem, conf, committed).changes if ch is not None]
    # two changes of different pairs, as if the previous cycle had ranked them improving
    a = singles[0]
    b = next(ch for ch in singles if {ch[1], ch[2]} != {a[1], a[2]})
    prev = problem.previous
    planner._memory = opt_module._Memory(t=prev.t, priority=np.packbits(prev.priority).tobytes(), ranked=(a, b))
    c = planner.candidates(problem, conf, committed)
    both = apply_change(apply_change(prev.priority & conf, a), b)
    at = [k for k, s in enumerate(c.sets) if np.array_equal(s, both)]
    assert at and at[0] < c.changes.index(a)  # combined, and before the single changes


def test_completion_turns_the_empty_set_into_fifos_set():
    from coopcli.planning.heur import order_by_urgency
    from coopcli.planning.opt import complete_set
    from coopcli.planning.planners import arrival_times

    cfg = PlannerConfig(candidate_cap=30)
    planner = OptPlanner(cfg, OptParams(complete=True))
    problem, conf, committed = _second_cycle(planner, "main-road")
    c = planner.candidates(problem, conf, committed)
    fifo = order_by_urgency(problem, -arrival_times(problem), cfg.fifo_window)
    assert c.fifo_at == c.empty_at
    assert np.array_equal(c.sets[c.fifo_at], complete_set(committed, fifo))
    assert len(c) <= 30 and len({s.tobytes() for s in c.sets}) == len(c)


def _counted_run(planner_name: str, cap: int, map_name: str, duration: float, monkeypatch):
    """Every cycle of a short simulated run (100 % CAVs): (predicted sets counted at predict_sets,
    prediction batches, Plan.predictions)."""
    sizes: list[int] = []
    real = planners_module.predict_sets

    def counting(problem, sets, cfg, st=None):
        sizes.append(len(sets))
        return real(problem, sets, cfg, st)

    monkeypatch.setattr(planners_module, "predict_sets", counting)
    cfg = SimConfig(duration=duration, planner=PlannerConfig(candidate_cap=cap))
    planner = make_planner(planner_name, planner_config(cfg))
    inner, cycles = planner._plan, []

    def recorded(problem):
        k = len(sizes)
        plan = inner(problem)
        cycles.append((sum(sizes[k:]), len(sizes) - k, plan.predictions))
        return plan

    planner._plan = recorded
    simulate_run(load_scenario(REPO / "maps" / f"{map_name}.json"), planner, 1.0, 0, cfg)
    return cycles


@pytest.mark.parametrize("planner_name, cap, map_name", [("opt+complete", 12, "main-road"),
                                                         ("opt", 20, "roundabout-4")])
def test_at_most_candidate_cap_predictions_per_cycle_re_predictions_included(planner_name, cap, map_name, monkeypatch):
    cycles = _counted_run(planner_name, cap, map_name, 10.0, monkeypatch)
    assert len(cycles) == 50
    assert all(counted == reported for counted, _, reported in cycles)  # Plan.predictions is the count
    assert max(counted for counted, _, _ in cycles) == cap  # the cap binds ...
    assert all(counted <= cap for counted, _, _ in cycles)  # ... and holds
    if planner_name == "opt+complete":
        assert any(batches == 2 for _, batches, _ in cycles)  # a re-prediction happened within the cap


class _Clock:
    """A stand-in for the `time` module whose perf_counter advances `step` seconds per call (a
    machine `step / real cost` times slower)."""

    def __init__(self, step: float) -> None:
        self.now, self.step = 0.0, step

    def perf_counter(self) -> float:
        self.now += self.step
        return self.now


def _plans(planner_cfg: PlannerConfig, step: float, monkeypatch) -> list[tuple]:
    monkeypatch.setattr(opt_module, "time", _Clock(step))
    cfg = SimConfig(duration=5.0, planner=planner_cfg)
    planner = make_planner("opt", planner_config(cfg))
    inner, out = planner._plan, []

    def recorded(problem):
        plan = inner(problem)
        out.append((problem.t, plan.priority.tobytes(), plan.constraints.rows(), plan.fallback, plan.predictions))
        return plan

    planner._plan = recorded
    simulate_run(load_scenario(REPO / "maps" / "main-road.json"), planner, 1.0, 0, cfg)
    return out


def test_the_count_budget_gives_the_same_plans_on_a_fast_and_a_slow_machine(monkeypatch):
    count = PlannerConfig(budget_predictions=25)
    fast, slow = _plans(count, 1e-6, monkeypatch), _plans(count, 1.0, monkeypatch)
    assert fast == slow
    assert any(over for *_, over, n in fast if n == 0)  # some cycles were over budget: the rule acted
    # the wall clock does not: the slow machine keeps the maneuver in force where the fast one plans
    clock = PlannerConfig(realtime=True)
    assert _plans(clock, 1e-6, monkeypatch) != _plans(clock, 1.0, monkeypatch)


def test_over_the_count_budget_the_maneuver_in_force_is_kept():
    idx, st, prev = _reversal_scene()
    problem = PlanningProblem(index=idx, state=st, t=2.0, previous=prev)
    kept = OptPlanner(params=OptParams(budget_predictions=1)).plan(problem)
    assert kept.fallback and kept.predictions == 0 and np.array_equal(kept.priority, prev.priority)
    # opt+cut: the most promising candidates that fit instead (here P*_{k-1} and the empty set)
    cut = OptPlanner(params=OptParams(budget_predictions=2, cut=True)).plan(problem)
    assert not cut.fallback and cut.predictions == 2
    free = OptPlanner(params=OptParams()).plan(problem)
    assert free.predictions > 2 and not free.fallback


def test_over_the_wall_clock_budget_the_paper_predicts_everything_and_keeps_the_maneuver():
    idx, st, prev = _reversal_scene()
    problem = PlanningProblem(index=idx, state=st, t=2.0, previous=prev)
    full = OptPlanner(params=OptParams()).plan(problem).predictions
    late = OptPlanner(params=OptParams(realtime=True, budget=1e-6)).plan(problem)
    assert late.fallback and late.predictions == full and np.array_equal(late.priority, prev.priority)


def test_improvements_are_flags_of_the_planner_name():
    paper = make_planner("opt")
    assert not (paper.params.complete or paper.params.cut)
    both = make_planner("opt+complete+cut", PlannerConfig(budget_predictions=40))
    assert both.params.complete and both.params.cut
    assert both.params.budget_predictions == 40
    with pytest.raises(ValueError, match="unknown option"):
        make_planner("opt+fast")
    with pytest.raises(ValueError, match="takes none"):
        make_planner("fifo+complete")
    with pytest.raises(ValueError, match="budget_predictions"):
        PlannerConfig(budget_predictions=0)


def test_a_sweep_spells_each_variant_once_and_checks_its_flags():
    assert canonical_planner("opt+cut+complete+cut") == "opt+complete+cut"
    spec = SweepSpec(maps=("m.json",), planners=("opt", "opt+cut+complete", "opt+complete+cut"))
    assert spec.planners == ("opt", "opt+complete+cut")
    check_planners(spec.planners)
    with pytest.raises(SweepError, match="unknown option"):
        check_planners(("opt+nope",))
