"""Sweep spec, expansion, store, resume after a kill, error rows, parallel execution (fake simulator)."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from coopcli.experiments import (
    ResultsStore,
    SweepError,
    SweepSpec,
    expand,
    load_spec_file,
    parse_floats,
    parse_ints,
    run_sweep,
)
from coopcli.experiments.errors import BackendUnavailableError
from tests.experiments.fake_runs import fake_run

REPO = Path(__file__).resolve().parents[2]
TJ = str(REPO / "maps" / "t-junction.json")
RBL = str(REPO / "maps" / "right-before-left.json")


def small_spec(**kw) -> SweepSpec:
    values = dict(maps=(TJ, RBL), planners=("none", "fifo"), cav_shares=(0.0, 1.0), seeds=(0, 1, 2), duration=10.0)
    values.update(kw)
    return SweepSpec(**values)


def test_parse_ranges():
    assert parse_floats("0:1:0.1") == (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    assert parse_floats("0,0.4,1") == (0.0, 0.4, 1.0)
    assert parse_floats("0.4") == (0.4,)
    assert parse_ints("0-9") == tuple(range(10))
    assert parse_ints("0-2,7") == (0, 1, 2, 7)
    with pytest.raises(SweepError):
        parse_ints("a-b")
    with pytest.raises(SweepError):
        parse_floats("1:0:0.1")


def test_spec_validation():
    with pytest.raises(SweepError, match="CAV shares"):
        small_spec(cav_shares=(1.5,))
    with pytest.raises(SweepError, match="no maps"):
        SweepSpec(maps=())
    with pytest.raises(SweepError, match="unknown sweep setting"):
        SweepSpec.from_sources({"maps": (TJ,)}, colour="red")


def test_expand_ids_stable_and_sensitive():
    runs = expand(small_spec())
    assert len(runs) == 2 * 2 * 2 * 3 == small_spec().n_runs
    assert len({rid for rid, _ in runs}) == len(runs)
    assert expand(small_spec()) == runs  # stable
    other = dict(expand(small_spec(duration=20.0)))
    assert not set(other) & {rid for rid, _ in runs}  # settings enter the id
    # planners of one scenario are adjacent
    assert [k.planner for _, k in runs[:2]] == ["none", "fifo"]


def test_toml_file_and_overrides(tmp_path):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(
        f'maps = ["{REPO}/maps/t-*.json"]\nplanners = ["none", "nc"]\ncav_shares = "0:1:0.5"\nseeds = "0-3"\n'
        "duration = 30.0\n[sim]\nrealtime = true\n"
    )
    values = load_spec_file(cfg)
    spec = SweepSpec.from_sources(values, seeds=(7,), duration=None)
    assert spec.maps == (TJ,)
    assert spec.planners == ("none", "nc")
    assert spec.cav_shares == (0.0, 0.5, 1.0)
    assert spec.seeds == (7,)  # command line wins
    assert spec.duration == 30.0  # None = not given on the command line
    assert spec.sim == {"realtime": True}
    bad = tmp_path / "bad.toml"
    bad.write_text("colour = 1\n")
    with pytest.raises(SweepError, match="unknown key 'colour'"):
        load_spec_file(bad)
    bad.write_text("maps = [\n")
    with pytest.raises(SweepError, match="not TOML"):
        load_spec_file(bad)


def test_planner_and_simulation_tables_reach_the_configs(tmp_path):
    from coopcli.experiments.runner import build_sim_config
    from coopcli.simulation.config import SimConfig

    cfg = tmp_path / "abl.toml"
    cfg.write_text(
        f'maps = ["{TJ}"]\nlatency = 0.3\n'
        "[planner]\nswitching_cost = 0.0\nweight_time = 5.0\ncandidate_cap = 20\nhorizon = 8.0\nstop_penalty = 0.0\n"
        "[simulation]\nplanner_period = 0.4\nreinsert_before = 50.0\n[simulation.cav]\na_max = 1.5\n"
    )
    spec = SweepSpec.from_sources(load_spec_file(cfg))
    config = build_sim_config(SimConfig, spec.sim_options())
    assert (config.planner.switching_cost, config.planner.weight_time, config.planner.candidate_cap,
            config.planner.horizon) == (0.0, 5.0, 20, 8.0)
    assert config.latency == 0.3 and config.planner_period == 0.4 and config.reinsert_before == 50.0
    assert config.cav.a_max == 1.5
    # the planner table enters the run id; no table = the ids of before
    plain = SweepSpec(maps=(TJ,), latency=0.3, sim=spec.sim)
    assert not {i for i, _ in expand(spec)} & {i for i, _ in expand(plain)}
    assert "planner" not in plain.sim_options()
    # the stop penalty is a planner constant like the others
    assert build_sim_config(SimConfig, {"planner": {"stop_penalty": 2.0}}).planner.stop_penalty == 2.0


def test_a_nested_table_sets_a_drawn_hdv_parameter_and_a_bad_one_is_one_error():
    from coopcli.experiments.runner import build_sim_config
    from coopcli.simulation.config import SimConfig

    fixed = {"mean": 5.0, "sd": 0.0, "lo": 5.0, "hi": 5.0}
    config = build_sim_config(SimConfig, {"hdv": {"critical_gap": fixed, "a": 1.2}, "hdv_routes_known": True})
    assert (config.hdv.critical_gap.sd, config.hdv.critical_gap.lo, config.hdv.a) == (0.0, 5.0, 1.2)
    assert config.hdv.time_headway == SimConfig().hdv.time_headway and config.hdv_routes_known
    with pytest.raises(SweepError, match=r"unknown hdv\.critical_gap setting\(s\) median"):
        build_sim_config(SimConfig, {"hdv": {"critical_gap": {"median": 5.0}}})
    with pytest.raises(SweepError, match="bad hdv.critical_gap setting"):
        build_sim_config(SimConfig, {"hdv": {"critical_gap": {"mean": 9.0}}})  # outside [lo, hi]


@pytest.mark.parametrize("text, message", [
    ("[planner]\nswitch_cost = 1.0\n", "unknown [planner] key 'switch_cost'"),
    ("[simulation]\nhorizon = 12.0\n", "unknown [simulation] key 'horizon'"),
    ("[sim]\nhdv_model = 'idm'\n", "unknown [simulation] key 'hdv_model'"),
    ("[simulation.cav]\nwarp = 1\n", "unknown [simulation.cav] key 'warp'"),
    ("[simulation.planner]\nhorizon = 1\n", "[planner] table"),
])
def test_unknown_config_keys_fail_in_one_line(tmp_path, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f'maps = ["{TJ}"]\n' + text)
    with pytest.raises(SweepError) as e:
        load_spec_file(cfg)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_shipped_ablation_config_parses():
    values = load_spec_file_in(REPO, REPO / "examples" / "ablation_switching_cost.toml")
    spec = SweepSpec.from_sources(values)
    assert spec.planner["switching_cost"] == 0.0 and spec.n_runs > 0


def test_shipped_example_config_parses():
    values = load_spec_file_in(REPO, REPO / "examples" / "sweep.toml")
    spec = SweepSpec.from_sources(values)
    assert set(spec.planners) == {"none", "nc", "fifo"} and spec.n_runs > 0


def load_spec_file_in(cwd: Path, path: Path) -> dict:
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return load_spec_file(path)
    finally:
        os.chdir(old)


def test_sweep_stores_every_run_and_rerun_skips(tmp_path):
    store, log = tmp_path / "r.sqlite", tmp_path / "calls.txt"
    spec = small_spec()
    s = run_sweep(spec, store, jobs=1, run_fn=fake_run, exec_options={"call_log": str(log)}, progress=False)
    assert (s.total, s.skipped, s.ok, s.error) == (24, 0, 24, 0)
    s = run_sweep(spec, store, jobs=1, run_fn=fake_run, exec_options={"call_log": str(log)}, progress=False)
    assert (s.skipped, s.ran) == (24, 0)
    assert len(log.read_text().splitlines()) == 24
    with ResultsStore(store) as st:
        df = st.to_frame()
    assert len(df) == 24 and set(df.status) == {"ok"}
    assert set(df.scene_kind) == {"main_road", "right_before_left"}
    row = df[(df["map"] == "t-junction") & (df.planner == "none") & (df.cav_share == 0.0) & (df.seed == 0)].iloc[0]
    assert row.wait_time_s == pytest.approx(0.5)  # slot 0 stands 1 s, slot 1 never: mean 0.5 s
    assert json.loads(row.meta)["run"]["planner"] == "none"


def test_error_rows_and_retry(tmp_path):
    store = tmp_path / "r.sqlite"
    spec = small_spec()
    s = run_sweep(spec, store, jobs=1, run_fn=fake_run, exec_options={"fail_seed": 1}, progress=False)
    assert (s.ok, s.error) == (16, 8)  # seed 1 fails for every map/planner/share; the sweep goes on
    with ResultsStore(store) as st:
        df = st.to_frame()
        err = df[df.status == "error"]
        assert set(err.seed) == {1}
        assert err.error.str.contains("ValueError: simulated failure for seed 1").all()
        assert err.wait_time_s.isna().all()
    s = run_sweep(spec, store, jobs=1, run_fn=fake_run, progress=False)  # rerun retries the errors only
    assert (s.skipped, s.ok, s.error) == (16, 8, 0)
    with ResultsStore(store) as st:
        assert st.counts() == {"ok": 24}


def test_partial_then_full_sweep_runs_each_once(tmp_path):
    store, log = tmp_path / "r.sqlite", tmp_path / "calls.txt"
    opts = {"call_log": str(log)}
    run_sweep(small_spec(seeds=(0,)), store, jobs=1, run_fn=fake_run, exec_options=opts, progress=False)
    s = run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, exec_options=opts, progress=False)
    assert (s.skipped, s.ran) == (8, 16)
    lines = log.read_text().splitlines()
    assert len(lines) == len(set(lines)) == 24


def test_keyboard_interrupt_midway_then_resume(tmp_path):
    store, log = tmp_path / "r.sqlite", tmp_path / "calls.txt"
    spec = small_spec()
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, store, jobs=1, run_fn=fake_run, exec_options={"call_log": str(log), "interrupt_after": 5},
                  progress=False)
    with ResultsStore(store) as st:
        assert st.counts() == {"ok": 5}
    s = run_sweep(spec, store, jobs=1, run_fn=fake_run, exec_options={"call_log": str(log)}, progress=False)
    assert (s.skipped, s.ok) == (5, 19)
    lines = log.read_text().splitlines()
    assert len(lines) == len(set(lines)) == 24


def test_killed_process_midway_then_resume(tmp_path):
    """os._exit in the middle of a sweep (as a crash or kill -9 would): rerun finishes, every run once."""
    store, log = tmp_path / "r.sqlite", tmp_path / "calls.txt"
    code = (
        "import sys; sys.path.insert(0, {repo!r})\n"
        "from pathlib import Path\n"
        "from tests.experiments.test_sweep import small_spec\n"
        "from tests.experiments.fake_runs import fake_run\n"
        "from coopcli.experiments import run_sweep\n"
        "run_sweep(small_spec(), Path({store!r}), jobs=1, run_fn=fake_run,\n"
        "          exec_options={{'call_log': {log!r}, 'exit_after': 7}}, progress=False)\n"
    ).format(repo=str(REPO), store=str(store), log=str(log))
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 3, p.stderr
    with sqlite3.connect(store) as db:
        assert db.execute("SELECT COUNT(*) FROM runs WHERE status='ok'").fetchone()[0] == 7
    s = run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, exec_options={"call_log": str(log)}, progress=False)
    assert (s.skipped, s.ok, s.error) == (7, 17, 0)
    with sqlite3.connect(store) as db:
        ids = [r[0] for r in db.execute("SELECT run_id FROM runs")]
    assert sorted(ids) == sorted(rid for rid, _ in expand(small_spec()))
    lines = log.read_text().splitlines()
    assert len(lines) == len(set(lines)) == 24


def test_parallel_loky_matches_sequential(tmp_path):
    spec = small_spec()
    run_sweep(spec, tmp_path / "seq.sqlite", jobs=1, run_fn=fake_run, progress=False)
    s = run_sweep(spec, tmp_path / "par.sqlite", jobs=2, backend="loky", run_fn=fake_run, progress=False)
    assert s.ok == 24
    cols = ["run_id", "wait_time_s", "throughput_per_h", "stopped_share", "max_cycle_ms"]
    with ResultsStore(tmp_path / "seq.sqlite") as a, ResultsStore(tmp_path / "par.sqlite") as b:
        da, db = a.to_frame()[cols].sort_values("run_id"), b.to_frame()[cols].sort_values("run_id")
    assert da.reset_index(drop=True).equals(db.reset_index(drop=True))
    with ResultsStore(tmp_path / "par.sqlite") as b:
        pids = {json.loads(m)["pid"] for m in b.to_frame().meta}
    assert os.getpid() not in pids  # ran in worker processes


def test_save_tracks(tmp_path):
    import numpy as np

    spec = small_spec(maps=(TJ,), planners=("fifo",), cav_shares=(1.0,), seeds=(0,))
    run_sweep(spec, tmp_path / "r.sqlite", jobs=1, run_fn=fake_run, save_tracks_dir=tmp_path / "tracks", progress=False)
    with ResultsStore(tmp_path / "r.sqlite") as store:
        assert set(store.to_frame().status) == {"ok"}
    (rid, _), = expand(spec)
    z = np.load(tmp_path / "tracks" / f"{rid}.npz")
    assert z["v"].shape == (100, 2) and json.loads(str(z["meta"]))["planner"] == "fifo"
    # the same trajectories as canonical tracks and in the inD layout, readable by our readers
    import pandas as pd

    from coopcli.datasets.ind import read_ind

    canonical = pd.read_parquet(tmp_path / "tracks" / f"{rid}.parquet")
    assert {"recording_id", "track_id", "t", "x", "y", "heading", "v"} <= set(canonical.columns)
    ind_folder = tmp_path / "tracks" / f"{rid}_ind"
    assert (ind_folder / "00_tracks.csv").exists()
    back = read_ind(ind_folder / "00_tracks.csv")
    back = getattr(back, "tracks", back)
    assert len(back) == len(canonical)


@pytest.mark.parametrize("backend", ["dask", "ray"])
def test_cluster_backends_missing_fail_clearly(tmp_path, backend, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed" if backend == "dask" else "ray", None)  # not installed
    with pytest.raises(BackendUnavailableError, match=r"pip install 'coopcli\[cluster\]'"):
        run_sweep(small_spec(), tmp_path / "r.sqlite", jobs=2, backend=backend, run_fn=fake_run, progress=False)
    assert list(tmp_path.iterdir()) == []  # no empty store left behind


def test_bad_backend_and_store(tmp_path):
    with pytest.raises(SweepError, match="unknown backend"):
        run_sweep(small_spec(), tmp_path / "r.sqlite", backend="mpi", run_fn=fake_run, progress=False)
    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database at all" * 100)
    with pytest.raises(SweepError, match="not a coop results store"):
        ResultsStore(junk)


def test_a_foreign_sqlite_file_is_refused_untouched(tmp_path):
    other = tmp_path / "tracks.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE runs (run_id TEXT, status TEXT)")  # even a table of the same name
        db.execute("CREATE TABLE tracks (x REAL)")
    db.close()
    before = other.read_bytes()
    for create in (True, False):
        with pytest.raises(SweepError, match=r"tracks.sqlite: not a coop results store \(an SQLite database with the table\(s\) runs, tracks\)"):
            ResultsStore(other, create=create)
    with pytest.raises(SweepError, match="not a coop results store"):
        run_sweep(small_spec(), other, jobs=1, run_fn=fake_run, progress=False)
    assert other.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["tracks.sqlite"]


def test_a_store_is_marked_and_a_store_of_before_the_mark_is_resumed(tmp_path):
    from coopcli.experiments.store import APPLICATION_ID

    store = tmp_path / "r.sqlite"
    run_sweep(small_spec(seeds=(0,)), store, jobs=1, run_fn=fake_run, progress=False)
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        db.execute("PRAGMA application_id = 0")  # as written before the mark
    db.close()
    s = run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, progress=False)
    assert (s.skipped, s.ok) == (8, 16)
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    db.close()
    empty = tmp_path / "empty.sqlite"
    empty.touch()  # an empty file holds nothing to lose: it becomes a store
    assert run_sweep(small_spec(seeds=(0,)), empty, jobs=1, run_fn=fake_run, progress=False).ok == 8
    touched = tmp_path / "touched.sqlite"
    touched.touch()
    with pytest.raises(SweepError, match="empty file, not a coop results store"):
        ResultsStore(touched, create=False)  # `coop report` of it


def test_bad_input_fails_before_the_store_is_written(tmp_path):
    from coopcli.errors import SchemaError

    bad = tmp_path / "w.json"
    bad.write_text('{"hello": 1}\n')
    store = tmp_path / "r.sqlite"
    with pytest.raises(SchemaError, match=r"w.json: \$: missing field 'schema_version'"):
        run_sweep(small_spec(maps=(TJ, str(bad))), store, jobs=1, run_fn=fake_run, progress=False)
    with pytest.raises(SweepError, match="unknown planner"):
        run_sweep(small_spec(planners=("none", "fifi")), store, jobs=1, run_fn=fake_run, progress=False)
    with pytest.raises(SweepError, match="unknown simulation setting"):
        run_sweep(small_spec(sim={"warp": 9}), store, jobs=1, progress=False)
    with pytest.raises(SweepError, match="--address needs"):
        run_sweep(small_spec(), store, jobs=1, address="tcp://x:1", run_fn=fake_run, progress=False)
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(SweepError, match="a-file: --save-tracks needs a folder"):
        run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, save_tracks_dir=tmp_path / "a-file", progress=False)
    with pytest.raises(SweepError, match="--log-plans needs a file name"):
        run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, exec_options={"log_plans": str(tmp_path)}, progress=False)
    assert not store.exists()


def test_summary_counts_failures_and_names_the_first_in_spec_order(tmp_path):
    store = tmp_path / "r.sqlite"
    s = run_sweep(small_spec(), store, jobs=2, run_fn=fake_run, exec_options={"fail_seed": 2}, progress=False)
    assert (s.ok, s.error) == (16, 8)
    assert s.first_error == "t-junction/none/cav_share=0/seed=2: ValueError: simulated failure for seed 2"
    line = s.failure_line(store)
    assert line.startswith(f"{store}: 8 of 24 runs failed") and "\n" not in line and line.endswith(s.first_error)
    assert run_sweep(small_spec(), store, jobs=1, run_fn=fake_run, progress=False).first_error is None


def test_other_settings_are_noted_once_per_sweep(tmp_path):
    store, notes = tmp_path / "r.sqlite", []
    run_sweep(small_spec(seeds=(0,)), store, jobs=1, run_fn=fake_run, progress=False, notify=notes.append)
    run_sweep(small_spec(seeds=(0, 1)), store, jobs=1, run_fn=fake_run, progress=False, notify=notes.append)
    assert notes == []  # more seeds of the same settings
    run_sweep(small_spec(seeds=(0,), latency=0.3, planner={"switching_cost": 0.0}), store, jobs=1, run_fn=fake_run,
              progress=False, notify=notes.append)
    assert notes == [f"{store}: the store also holds runs of other settings (16 runs with latency=default, "
                     "planner.switching_cost=default; this sweep: latency=0.3, planner.switching_cost=0); "
                     "they are kept apart, never pooled: `coop report` writes one report per settings"]


def test_a_drawn_parameter_set_in_a_table_is_one_label_value():
    from coopcli.experiments.settings import describe_settings, settings_key

    fixed = settings_key({"hdv": {"critical_gap": {"mean": 5.0, "sd": 0.0, "lo": 5.0, "hi": 5.0}}, "hdv_routes_known": True})
    labels = describe_settings([fixed, settings_key({})])
    assert labels[fixed] == "hdv.critical_gap={hi=5, lo=5, mean=5, sd=0}, hdv_routes_known=true"
    assert labels[settings_key({})] == "hdv.critical_gap=default, hdv_routes_known=default"


def _as_written_before_metrics_version_2(store: Path) -> None:
    """Turn a store into one written before the censored-trip metrics: no metrics_version column and
    the completed-trip figures under the default names (trips_measured for trips_completed)."""
    with sqlite3.connect(store) as db:
        db.execute('UPDATE runs SET wait_time_s = wait_time_completed_s, stopped_share = stopped_share_completed')
        db.execute('ALTER TABLE runs RENAME COLUMN trips_completed TO trips_measured')
        for c in ("metrics_version", "wait_time_completed_s", "stopped_share_completed", "trips_counted"):
            db.execute(f'ALTER TABLE runs DROP COLUMN "{c}"')
    db.close()


def test_rows_of_the_completed_trip_metrics_keep_their_meaning_and_are_rerun(tmp_path):
    store = tmp_path / "r.sqlite"
    run_sweep(small_spec(seeds=(0,)), store, jobs=1, run_fn=fake_run, progress=False)
    with ResultsStore(store) as st:
        today = st.to_frame().set_index("run_id")
    _as_written_before_metrics_version_2(store)
    with ResultsStore(store, create=False) as st:  # `coop report` of the old store
        old = st.to_frame().set_index("run_id")
        assert st.ok_ids() == set()
    # the old figure is the completed-trip one; the default one was never computed
    assert old["wait_time_completed_s"].tolist() == pytest.approx(today["wait_time_completed_s"].tolist())
    assert old["trips_completed"].tolist() == today["trips_completed"].tolist()
    assert old["wait_time_s"].isna().all() and old["stopped_share"].isna().all()
    from coopcli.report.report import write_report

    text = write_report(old.reset_index(), tmp_path / "report", n_boot=50)["report.md"].read_text()
    assert "8 runs were stored by an older coop that counted completed trips only" in text
    s = run_sweep(small_spec(seeds=(0,)), store, jobs=1, run_fn=fake_run, progress=False)
    assert (s.skipped, s.ok) == (0, 8)  # resumed: every old row is rerun with today's metrics
    with ResultsStore(store) as st:
        again = st.to_frame().set_index("run_id")
    assert again["wait_time_s"].tolist() == pytest.approx(today["wait_time_s"].tolist())
    assert (again["metrics_version"] == today["metrics_version"]).all()
