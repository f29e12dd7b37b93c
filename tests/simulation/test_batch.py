"""Batched runs: several independent runs of one map stepped as the slots of one world give, run
by run, exactly what each gives alone (issue 19, item 1)."""

from __future__ import annotations

import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.simulation.config import SimConfig
from coopcli.simulation.scenario_sampling import sample_scenario
from coopcli.simulation.simulate import RunSpec, route_exits, scene_index, simulate_run, simulate_runs
from tests.conftest import REPO
from tests.simulation.same_runs import run_differences


def test_each_run_of_a_batch_is_the_run_alone():
    # right-before-left with only CAVs and no planner deadlocks in seeds 2 and 3 at the same time:
    # a breaker shared by the batch would release one vehicle for both runs
    m = load_scenario(REPO / "maps" / "right-before-left.json")
    cfg = SimConfig(duration=40.0)
    five = sample_scenario(scene_index(m), route_exits(m), 4, 5, cfg.hdv)  # a run with fewer vehicles
    specs = [RunSpec("none", 1.0, 2), RunSpec("none", 1.0, 3), RunSpec("fifo", 0.4, 1), RunSpec("nc", 0.6, 0),
             RunSpec("opt", 1.0, 2), RunSpec("heur", 0.5, 4, sim_scenario=five)]
    batch = simulate_runs(m, specs, cfg)
    alone = [simulate_run(m, s.planner, s.cav_share, s.seed, cfg, sim_scenario=s.sim_scenario) for s in specs]
    assert batch[0].n_deadlocks > 0 and batch[1].n_deadlocks > 0  # the case the test is about
    for k, (b, a) in enumerate(zip(batch, alone)):
        assert run_differences(b, a) == [], f"run {k} ({specs[k]})"


@pytest.mark.parametrize("name", ["t-junction", "roundabout-4"])
def test_the_numpy_reference_batches_alike(name):
    m = load_scenario(REPO / "maps" / f"{name}.json")
    cfg = SimConfig(duration=12.0, n_vehicles=6)
    specs = [RunSpec("none", 0.0, 1), RunSpec("fifo", 1.0, 2)]
    ref = simulate_runs(m, specs, cfg, reference=True)
    for s, r in zip(specs, ref):
        assert run_differences(r, simulate_run(m, s.planner, s.cav_share, s.seed, cfg)) == []
