"""`coop render`: an animation of one run, vehicles drawn where the run has them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from coopcli.errors import UsageError
from coopcli.map.scenario_io import load_scenario
from coopcli.report.animation import _corners, _ranks, render_run
from coopcli.simulation.config import SimConfig
from coopcli.simulation.io import PlanLog
from coopcli.simulation.simulate import simulate_run
from tests.conftest import REPO


def test_rectangle_corners_follow_the_heading() -> None:
    c = _corners(np.array([0.0]), np.array([0.0]), np.array([np.pi / 2]), np.array([4.0]), np.array([2.0]))
    # heading north: the front-left corner is at x = -1 (left of north is west), y = +2
    assert np.allclose(c[0, 0], [-1.0, 2.0])


def test_rank_counts_the_cavs_that_go_first() -> None:
    record = {"priority": [[0, 1], [1, 2], [0, 2]], "maneuvers": [{"cav": k, "constraints": [[1.0, 0.0, 2.0]]} for k in (0, 1, 2)]}
    assert _ranks(record, 3) == {0: 0, 1: 1, 2: 2}


def test_render_writes_a_gif_with_one_frame_per_step_group(tmp_path: Path) -> None:
    m = load_scenario(REPO / "maps/t-junction.json")
    log = PlanLog()
    from dataclasses import replace

    run = simulate_run(m, "fifo", 1.0, 0, replace(SimConfig(), duration=4.0), on_cycle=log.append)
    n = render_run(run, m, tmp_path / "run.gif", plan_log=log.records, speedup=2.0, fps=5)
    assert Image.open(tmp_path / "run.gif").n_frames == n >= 10
    assert [p.name for p in tmp_path.iterdir()] == ["run.gif"]
    with pytest.raises(UsageError):
        render_run(run, m, tmp_path / "run.mp4")


# ----------------------------------------------------------------------------- replaying a sweep's runs

import dataclasses  # noqa: E402
import json  # noqa: E402

from coopcli.experiments import SweepSpec, expand, run_sweep  # noqa: E402
from coopcli.experiments.runner import save_tracks  # noqa: E402
from coopcli.metrics import run_metrics  # noqa: E402
from coopcli.report.replay import render_spec, saved_run, sweep_run  # noqa: E402
from coopcli.simulation.io import RunFileError, load_run, write_plan_log  # noqa: E402

TJ = str(REPO / "maps/t-junction.json")
# every simulate option that enters the run id away from its default
SETTINGS = dict(duration=4.0, dt=0.05, latency=0.2, n_vehicles=5, planner={"switching_cost": 0.5})


def _spec(**kw) -> SweepSpec:
    return SweepSpec(**{"maps": (TJ,), "planners": ("fifo",), "cav_shares": (0.5,), "seeds": (1,), **SETTINGS, **kw})


def test_a_saved_run_loads_back_whole(tmp_path: Path) -> None:
    m = load_scenario(TJ)
    run = simulate_run(m, "fifo", 1.0, 0, dataclasses.replace(SimConfig(), duration=8.0))
    save_tracks(run, tmp_path / "r.npz")
    back = load_run(tmp_path / "r.npz")
    for f in dataclasses.fields(run):
        a, b = getattr(run, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name
    assert back.meta == json.loads(json.dumps(run.meta))
    a, b = run_metrics(back, m).as_dict(), run_metrics(run, m).as_dict()
    assert a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)  # NaN == NaN
    assert a["trips_exited"] > 0


def test_bad_saved_runs_name_the_file_and_field(tmp_path: Path) -> None:
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(RunFileError, match="junk.npz: not a saved run"):
        load_run(tmp_path / "junk.npz")
    np.savez(tmp_path / "part.npz", t=np.zeros(3))
    with pytest.raises(RunFileError, match="part.npz: not a saved run: no route"):
        load_run(tmp_path / "part.npz")
    with pytest.raises(RunFileError, match="not found"):
        load_run(tmp_path / "missing.npz")


def test_sweep_run_is_the_run_simulate_made(tmp_path: Path) -> None:
    spec = _spec(planners=("none", "fifo"), cav_shares=(0.0, 0.5))
    run_sweep(spec, tmp_path / "r.sqlite", jobs=1, save_tracks_dir=tmp_path / "tracks", progress=False)
    ids = {key: rid for rid, key in expand(spec)}
    key = next(k for k in ids if k.planner == "fifo" and k.cav_share == 0.5)
    saved = load_run(tmp_path / "tracks" / f"{ids[key]}.npz")
    # narrowed by options, as `coop render --planner fifo --cav-share 0.5` does, or picked by id
    for show in (sweep_run(_spec()), sweep_run(spec, ids[key])):
        assert show.run_id == ids[key]
        assert show.run.x.shape == saved.x.shape and np.array_equal(show.run.trip, saved.trip)
        assert np.allclose(show.run.x, saved.x, atol=1e-9) and np.allclose(show.run.y, saved.y, atol=1e-9)
        assert show.plan_log and all("priority" in r for r in show.plan_log)
    with pytest.raises(UsageError, match="4 runs"):
        sweep_run(spec)
    with pytest.raises(UsageError, match="--run-id"):
        sweep_run(spec, "0123456789abcdef")


def test_render_spec_keeps_a_config_and_fills_render_defaults() -> None:
    assert render_spec({}, maps=(TJ,)).planners == ("fifo",)
    from_file = render_spec({"maps": (TJ,), "planners": ("none", "nc"), "seeds": (3, 4)}, seeds=(4,))
    assert (from_file.planners, from_file.cav_shares, from_file.seeds) == (("none", "nc"), (0.5,), (4,))


def test_saved_run_checks_the_map_and_plan_log(tmp_path: Path) -> None:
    m = load_scenario(TJ)
    log = PlanLog()
    run = simulate_run(m, "fifo", 1.0, 0, dataclasses.replace(SimConfig(), duration=3.0), on_cycle=log.append)
    save_tracks(run, tmp_path / "abc.npz")
    write_plan_log(tmp_path / "plans.jsonl", log.records)
    show = saved_run(tmp_path / "abc.npz", Path(TJ), tmp_path / "plans.jsonl")
    assert show.run_id == "abc" and len(show.plan_log) == len(log.records)
    with pytest.raises(UsageError, match="made on map 't-junction'"):
        saved_run(tmp_path / "abc.npz", REPO / "maps/roundabout-4.json")
    (tmp_path / "bad.jsonl").write_text('{"t": 0}\nnot json\n')
    with pytest.raises(RunFileError, match="bad.jsonl: line 2: not a plan-log record"):
        saved_run(tmp_path / "abc.npz", Path(TJ), tmp_path / "bad.jsonl")
