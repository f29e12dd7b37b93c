"""`coop show-map` and `coop render` end to end, through `python -m coopcli.cli.main` (what a user sees)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from tests.conftest import REPO
from tests.conftest import one_error_line as assert_one_error_line

BENDPLATZ = REPO / "maps/real/ind/bendplatz.json"


def coop(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, timeout=300)


@pytest.mark.parametrize("args,words", [
    (("--dpi", "-3"), ("--dpi", "-3")),
    (("--dpi", "0"), ("--dpi",)),
    (("--center", "1,2"), ("--radius",)),
    (("--radius", "5"), ("--center",)),
    (("--center", "1,2", "--radius", "-1"), ("--radius", "positive")),
])
def test_show_map_bad_options_give_one_line(tmp_path: Path, args, words) -> None:
    res = coop("show-map", BENDPLATZ, "-o", tmp_path / "m.png", *args, cwd=tmp_path)
    assert_one_error_line(res, *words)
    assert list(tmp_path.iterdir()) == []


def test_show_map_core_crop_and_no_labels(tmp_path: Path) -> None:
    full, crop, bare = tmp_path / "full.png", tmp_path / "crop.png", tmp_path / "bare.png"
    for out, extra in ((full, ()), (crop, ("--center", "56,-33", "--radius", "9")), (bare, ("--no-labels", "--no-inset"))):
        res = coop("show-map", BENDPLATZ, "-o", out, *extra, cwd=tmp_path)
        assert res.returncode == 0, res.stderr
    # the core panel makes the picture wider; cropping and --no-inset keep one map box
    assert imread(full).shape[1] > 1.5 * imread(crop).shape[1]
    assert imread(crop).shape == imread(bare).shape
    # --no-labels: fewer dark (text) pixels than with the labels, the same map otherwise
    with_labels = tmp_path / "labels.png"
    assert coop("show-map", BENDPLATZ, "-o", with_labels, "--no-inset", cwd=tmp_path).returncode == 0
    a, b = imread(with_labels)[..., :3], imread(bare)[..., :3]
    assert np.abs(a - b).max(axis=-1).astype(bool).mean() > 0.001


# ----------------------------------------------------------------------------- coop render

TJ = REPO / "maps/t-junction.json"
OPTIONS = ("--duration", "3", "--dt", "0.05", "--latency", "0.2", "--n-vehicles", "5")


@pytest.mark.slow  # ~50-60 s; the short CLI checks of this file run in CI
def test_render_animates_any_run_of_a_sweep(tmp_path: Path) -> None:
    from PIL import Image

    tracks = tmp_path / "tracks"
    res = coop("simulate", "--map", TJ, "--planners", "none,fifo", "--cav-shares", "0.5", "--seeds", "1", *OPTIONS,
               "--jobs", "1", "--no-progress", "--save-tracks", tracks, "-o", tmp_path / "r.sqlite", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    saved = {p.stem for p in tracks.glob("*.npz")}
    assert len(saved) == 2
    # the same options select one run and simulate it again: the id coop simulate gave it
    res = coop("render", "--map", TJ, "--planner", "fifo", "--cav-share", "0.5", "--seed", "1", *OPTIONS,
               "-o", tmp_path / "fifo.gif", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    fifo_id = res.stdout.strip().rsplit("(run ", 1)[1].rstrip(")")
    assert fifo_id in saved
    assert Image.open(tmp_path / "fifo.gif").n_frames == 16  # 3 s at 2 s per second and 10 fps, both ends
    # a config file: its two runs narrowed by --planner, or one picked by --run-id
    (tmp_path / "sweep.toml").write_text(
        f'maps = ["{TJ}"]\nplanners = ["none", "fifo"]\ncav_shares = [0.5]\nseeds = [1]\n'
        'duration = 3.0\ndt = 0.05\nlatency = 0.2\nn_vehicles = 5\n')
    none_id = (saved - {fifo_id}).pop()
    res = coop("render", "--config", "sweep.toml", "--run-id", none_id, "-o", tmp_path / "none.gif", cwd=tmp_path)
    assert res.returncode == 0 and f"(run {none_id})" in res.stdout and " of none " in res.stdout, res.stderr
    res = coop("render", "--config", "sweep.toml", "-o", tmp_path / "two.gif", cwd=tmp_path)
    assert_one_error_line(res, "2 runs", "--run-id")
    # the saved run itself, without simulating
    res = coop("render", "--run", tracks / f"{fifo_id}.npz", "--map", TJ, "-o", tmp_path / "replay.gif", cwd=tmp_path)
    assert res.returncode == 0 and f"(run {fifo_id})" in res.stdout, res.stderr
    a, b = Image.open(tmp_path / "fifo.gif"), Image.open(tmp_path / "replay.gif")
    assert a.n_frames == b.n_frames
    a.seek(10), b.seek(10)
    same = np.asarray(a.convert("RGB"), dtype=int) == np.asarray(b.convert("RGB"), dtype=int)
    assert same.all(axis=-1).mean() > 0.99  # the same vehicles in the same places


@pytest.mark.parametrize("args,words", [
    (("--run", "x.npz", "--map", TJ, "--seed", "3"), ("--run replays", "--seed")),
    (("--run", "x.npz"), ("--run needs --map",)),
    (("--run", "x.npz", "--map", TJ), ("x.npz", "saved run not found")),
    (("--map", TJ, "--speedup", "0"), ("--speedup",)),
    (("--map", TJ, "--planner", "zip"), ("zip",)),
    ((), ("--map",)),
])
def test_render_bad_input_gives_one_line(tmp_path: Path, args, words) -> None:
    res = coop("render", *args, "-o", tmp_path / "out.gif", cwd=tmp_path)
    assert_one_error_line(res, *words)
    assert not (tmp_path / "out.gif").exists()
