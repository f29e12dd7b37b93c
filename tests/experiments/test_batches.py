"""A sweep steps runs of one map together (`runner.execute_batch`): the store holds the same rows as
when every run goes alone."""

from __future__ import annotations

import numpy as np

from coopcli.experiments import ResultsStore, SweepSpec, expand, run_sweep
from coopcli.experiments.runner import RunTask, batches
from coopcli.metrics import WALL_CLOCK_FIELDS, RunMetrics
from tests.experiments.fake_runs import fake_run
from tests.experiments.test_sweep import TJ, small_spec

METRICS = [f for f in RunMetrics.__dataclass_fields__ if f not in WALL_CLOCK_FIELDS]


def _tasks(spec: SweepSpec, **kw) -> list[RunTask]:
    return [RunTask(rid, key, spec.sim_options(), **kw) for rid, key in expand(spec)]


def test_batches_hold_consecutive_runs_of_one_map_only():
    spec = small_spec()  # two maps
    tasks = _tasks(spec)
    groups = batches(tasks, 3)
    assert [t for g in groups for t in g] == tasks  # every run once, in order
    assert all(len(g) <= 3 and len({t.key.map for t in g}) == 1 for g in groups)
    assert max(len(g) for g in groups) == 3
    assert all(len(g) == 1 for g in batches(tasks, 1))
    # a stand-in run function (or SUMO, or a plan log) never shares a batch
    assert all(len(g) == 1 for g in batches(_tasks(spec, run_fn=fake_run), 3))
    assert all(len(g) == 1 for g in batches(_tasks(spec, exec_options={"log_plans": "p.jsonl"}), 3))


def test_a_batched_sweep_stores_what_runs_alone_store(tmp_path):
    spec = SweepSpec(maps=(TJ,), planners=("none", "nc", "fifo"), cav_shares=(0.4, 1.0), seeds=(0,), duration=8.0)
    frames = []
    for batch in (1, 4):
        store = tmp_path / f"b{batch}.sqlite"
        s = run_sweep(spec, store, jobs=1, batch=batch, progress=False)
        assert (s.ok, s.error) == (6, 0)
        with ResultsStore(store) as st:
            frames.append(st.to_frame().set_index("run_id").sort_index())
    alone, batched = frames
    assert list(alone.index) == list(batched.index)
    a, b = alone[METRICS].astype(float).to_numpy(), batched[METRICS].astype(float).to_numpy()
    assert np.array_equal(a, b, equal_nan=True)
    assert alone.trips_exited.sum() > 0  # the runs measured something to compare
