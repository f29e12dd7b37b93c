"""coop as a user installs it: a wheel carries every shipped map, model and sample, and an installed coop
finds them from any folder (coopcli.shipped), not through the source tree or the current folder.

The short tests build the wheel once (no build isolation, no dependencies) and install it without
dependencies into a temporary venv that sees this interpreter's site-packages for them (~20 s). The slow
one installs the project with its dependencies into a fresh venv and runs `coop demo` there.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from coopcli.map.scenario_io import map_difference
from tests.conftest import REPO

SHIPPED = ("maps", "models", "datasets")
NOT_SHIPPED = (".py", ".pyc")  # datasets/make_samples.py stays in the repository


def shipped_files() -> dict[str, Path]:
    """The repository's shipped files by their path inside coopcli/shipped/."""
    out = {}
    for top in SHIPPED:
        for f in sorted((REPO / top).rglob("*")):
            if f.is_file() and f.suffix not in NOT_SHIPPED and "__pycache__" not in f.parts:
                out[f.relative_to(REPO).as_posix()] = f
    return out


def run(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}  # no checkout on the path
    done = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, (args, done.stdout[-2000:], done.stderr[-4000:])
    return done


def source_copy(dest: Path) -> Path:
    """What a fresh clone holds for the build (the in-tree build writes build/ and *.egg-info beside it)."""
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, dest / name)
    for name in ("coopcli", *SHIPPED):
        shutil.copytree(REPO / name, dest / name, symlinks=True, ignore=skip)
    return dest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = source_copy(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("dist")
    run(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", out, src, cwd=out)
    (whl,) = out.glob("coopcli-*.whl")
    return whl


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv holding only the wheel; its dependencies come from this interpreter's site-packages (a .pth file
    adds those folders without running their .pth files, so the checkout's editable install stays out)."""
    venv = tmp_path_factory.mktemp("venv")
    run(sys.executable, "-m", "venv", "--without-pip", venv, cwd=venv)
    (purelib,) = (venv / "lib").glob("python3*/site-packages")
    (purelib / "_coop_test_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    run(sys.executable, "-m", "pip", "--python", venv / "bin" / "python", "install", "-q", "--no-deps", "--no-index",
        wheel, cwd=venv)
    return venv


def test_wheel_carries_every_shipped_file(wheel: Path) -> None:
    want = shipped_files()
    assert {"maps/roundabout-4.json", "maps/real/opendd/rdb7.xodr", "models/urgency/model.safetensors",
            "datasets/opendd-roundabout-4/trajectories_rdb1_v3.sqlite"} <= set(want)
    with zipfile.ZipFile(wheel) as z:
        inside = {n.removeprefix("coopcli/shipped/"): n for n in z.namelist() if n.startswith("coopcli/shipped/")}
        assert set(inside) - {"__init__.py"} == set(want)
        for rel, f in want.items():
            assert z.read(inside[rel]) == f.read_bytes(), rel


def test_installed_coop_finds_its_data_from_another_folder(installed: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "work"
    elsewhere.mkdir()
    py, coop = installed / "bin" / "python", installed / "bin" / "coop"
    probe = run(py, "-c", "; ".join([
        "import json, coopcli, coopcli.shipped as s",
        "import coopcli.cli.main",  # the command modules import one another through it
        "from coopcli.cli.learn_commands import DEFAULT_MODELS",
        "from coopcli.experiments.preset import paper_scenarios",
        "from coopcli.planning.urgency import default_model_dir, default_urgency",
        "default_urgency()",  # reads the shipped MLP_urg
        "n = sum(len(v) for v in paper_scenarios(0.01).values())",  # every map of the paper preset is there
        "print(json.dumps({'package': coopcli.__file__, 'maps': str(s.maps_dir()), 'models': str(DEFAULT_MODELS),"
        " 'urgency': str(default_model_dir()), 'datasets': str(s.datasets_dir()), 'maps_json': len(s.shipped_maps()),"
        " 'preset': n}))",
    ]), cwd=elsewhere)
    where = json.loads(probe.stdout)
    site_dir = Path(where["package"]).parent.parent
    assert site_dir.is_relative_to(installed.resolve()), where  # the wheel's copy, not the checkout
    for key in ("maps", "models", "urgency", "datasets"):
        assert Path(where[key]).is_relative_to(site_dir / "coopcli" / "shipped"), (key, where)
    assert where["maps_json"] == 7 and where["preset"] == 4
    xodr = Path(where["maps"]) / "t-junction.xodr"
    run(coop, "import-map", xodr, "-o", "t.json", cwd=elsewhere)
    shipped = json.loads((REPO / "maps" / "t-junction.json").read_text())
    assert map_difference(json.loads((elsewhere / "t.json").read_text()), shipped) is None
    run(coop, "show-map", "t.json", "-o", "t.png", cwd=elsewhere)
    assert (elsewhere / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in elsewhere.iterdir()) == ["t.json", "t.png"]


@pytest.mark.slow
def test_fresh_venv_install_runs_the_demo(tmp_path: Path) -> None:
    """pip install of the project (not editable, dependencies at the versions of constraints.txt) into a new
    venv, then `coop demo` in a folder outside the repository (a few minutes)."""
    (tmp_path / "src").mkdir()
    src = source_copy(tmp_path / "src")
    venv = tmp_path / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv, cwd=tmp_path)
    run(sys.executable, "-m", "pip", "--python", venv / "bin" / "python", "install", "-q",
        "-c", REPO / "constraints.txt", src, cwd=tmp_path, timeout=1800)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = run(venv / "bin" / "coop", "demo", cwd=elsewhere, timeout=1800)
    assert "36 runs ok, 0 failed" in done.stdout, done.stdout
    for name in ("main-road.json", "roundabout-4.png", "results.sqlite", "report/report.md", "roundabout-4-fifo.gif"):
        assert (elsewhere / "demo-output" / name).exists(), name
