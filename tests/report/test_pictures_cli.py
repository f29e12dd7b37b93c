"""`coop show-map` and `coop render` end to end, through `python -m coopcli.cli.main` (what a user sees)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from tests.conftest import REPO

BENDPLATZ = REPO / "maps/real/ind/bendplatz.json"


def coop(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, timeout=300)


def assert_one_error_line(res: subprocess.CompletedProcess, *words: str) -> None:
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("coop: error: "), res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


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
