"""Sweeps on a cluster: a dask LocalCluster (2 worker processes) and a local ray instance store every
run exactly once with the metrics of the loky backend, and a worker lost mid-sweep loses no finished
run. Skipped when the `[cluster]` extra (dask.distributed, ray) is not installed."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from coopcli.experiments import ResultsStore, SweepError, SweepSpec, expand, run_sweep
from coopcli.experiments.errors import BackendUnavailableError
from coopcli.metrics import WALL_CLOCK_FIELDS, RunMetrics
from tests.experiments.fake_runs import fake_run
from tests.experiments.test_sweep import TJ, small_spec

# 4 runs of the real simulator, about a second each once a worker has compiled the step
SIM_SPEC = SweepSpec(maps=(TJ,), planners=("none", "fifo"), cav_shares=(0.4,), seeds=(0, 1), duration=10.0)
# what the simulator decides; the planner's cycle times are wall-clock and differ between any two runs
METRICS = [f for f in RunMetrics.__dataclass_fields__ if f not in WALL_CLOCK_FIELDS]
FAKE_SPEC = small_spec(maps=(TJ,))  # 12 stand-in runs


def stored(store: Path) -> pd.DataFrame:
    with ResultsStore(store) as st:
        return st.to_frame()


def assert_every_run_once(df: pd.DataFrame, spec: SweepSpec) -> None:
    assert df.run_id.is_unique
    assert sorted(df.run_id) == sorted(rid for rid, _ in expand(spec))
    assert set(df.status) == {"ok"}


def assert_same_metrics(df: pd.DataFrame, reference: pd.DataFrame) -> None:
    a = df.set_index("run_id").loc[reference.run_id, METRICS].astype(float).to_numpy()
    b = reference.set_index("run_id")[METRICS].astype(float).to_numpy()
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True)


@pytest.fixture(scope="module")
def loky_runs(tmp_path_factory) -> pd.DataFrame:
    store = tmp_path_factory.mktemp("loky") / "loky.sqlite"
    s = run_sweep(SIM_SPEC, store, jobs=2, backend="loky", progress=False)
    assert (s.ok, s.error) == (4, 0)
    df = stored(store)
    assert df.trips_exited.sum() > 0  # the runs measured something to compare
    return df


@pytest.mark.parametrize("backend, package", [("dask", "distributed"),
                                              pytest.param("ray", "ray", marks=pytest.mark.slow)])
def test_cluster_sweep_matches_loky(tmp_path, loky_runs, backend, package):
    """A Dask LocalCluster (2 worker processes) or a local Ray instance runs every run once, in its own
    worker processes, with the metrics of the joblib (loky) backend."""
    pytest.importorskip(package)
    store = tmp_path / f"{backend}.sqlite"
    s = run_sweep(SIM_SPEC, store, jobs=2, backend=backend, progress=False)
    assert (s.total, s.ok, s.error) == (4, 4, 0)
    df = stored(store)
    assert_every_run_once(df, SIM_SPEC)
    assert_same_metrics(df, loky_runs)
    assert os.getpid() not in {json.loads(m)["pid"] for m in df.meta}  # ran in the cluster's worker processes


@pytest.mark.parametrize("backend", ["dask", pytest.param("ray", marks=pytest.mark.slow)])
def test_a_worker_lost_once_is_replaced_and_the_sweep_completes(tmp_path, backend):
    """A worker process dies after 4 runs (as a killed node would); the engine reruns its task, and any
    result it still held, on another worker, and the sweep finishes in the same call, every run stored
    once."""
    pytest.importorskip("distributed" if backend == "dask" else "ray")
    store, log, marker = tmp_path / "r.sqlite", tmp_path / "calls.txt", tmp_path / "died"
    opts = {"call_log": str(log), "exit_after": 4, "exit_once": str(marker)}
    s = run_sweep(FAKE_SPEC, store, jobs=2, backend=backend, run_fn=fake_run, exec_options=opts, progress=False)
    assert marker.exists()  # a worker did die
    assert (s.ok, s.error) == (12, 0)
    assert_every_run_once(stored(store), FAKE_SPEC)
    # every run was started; a result lost with the dead worker's memory was computed again
    assert len(set(log.read_text().splitlines())) == 12


@pytest.mark.slow
def test_dask_workers_dying_stop_the_sweep_and_a_rerun_completes_it(tmp_path):
    """Every worker dies from the 5th run on, and the scheduler (a running one, joined by its address)
    gives up at once (allowed-failures 0): the sweep stops with one error, every run that finished is
    in the store, and a rerun on the same scheduler does only the rest."""
    pytest.importorskip("distributed")
    import dask
    from distributed import LocalCluster

    store, log = tmp_path / "r.sqlite", tmp_path / "calls.txt"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with pytest.raises(SweepError, match="a worker died .*rerun to resume"):
            run_sweep(FAKE_SPEC, store, jobs=2, backend="dask", address=cluster.scheduler_address, run_fn=fake_run,
                      exec_options={"call_log": str(log), "exit_after": 4}, progress=False)
        before = stored(store)
        assert set(before.status) == {"ok"} and 0 < len(before) <= 4
        started = len(log.read_text().splitlines())
        s = run_sweep(FAKE_SPEC, store, jobs=2, backend="dask", address=cluster.scheduler_address, run_fn=fake_run,
                      exec_options={"call_log": str(log)}, progress=False)
    assert (s.skipped, s.ok, s.error) == (len(before), 12 - len(before), 0)
    after = stored(store)
    assert_every_run_once(after, FAKE_SPEC)
    # the finished runs were kept, not redone: the rerun ran exactly the others
    assert len(log.read_text().splitlines()) - started == 12 - len(before)
    assert set(after.set_index("run_id").loc[before.run_id, "created"]) == set(before.created)


def test_an_unreachable_dask_scheduler_fails_in_one_error_and_leaves_no_store(tmp_path):
    pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(BackendUnavailableError, match="cannot reach the dask scheduler at tcp://127.0.0.1:1"):
            run_sweep(small_spec(), tmp_path / "r.sqlite", backend="dask", address="tcp://127.0.0.1:1", run_fn=fake_run,
                      progress=False)
    assert list(tmp_path.iterdir()) == []
