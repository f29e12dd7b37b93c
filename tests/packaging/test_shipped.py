"""coopcli.shipped: the one place that finds the shipped maps, models and samples; every default uses it and
none depends on the current folder (tests/packaging/test_wheel.py checks the same in an installed wheel)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from coopcli import shipped
from coopcli.cli.main import app
from coopcli.experiments.preset import paper_scenarios
from coopcli.planning.urgency import default_model_dir, default_urgency
from tests.conftest import REPO


def test_a_checkout_reads_its_top_level_folders() -> None:
    assert shipped.maps_dir() == (REPO / "maps").resolve()
    assert shipped.models_dir() == (REPO / "models").resolve()
    assert shipped.datasets_dir() == (REPO / "datasets").resolve()
    assert [p.name for p in shipped.shipped_maps()] == sorted(p.name for p in (REPO / "maps").glob("*.json"))
    assert len(shipped.shipped_maps()) == 7


def test_defaults_do_not_depend_on_the_current_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert default_model_dir() == shipped.models_dir() / "urgency"
    assert default_urgency() is not None
    maps = {Path(m) for group in paper_scenarios(0.01).values() for m, _ in group}
    assert maps and all(m.is_file() and m.is_relative_to(shipped.maps_dir()) for m in maps)


def test_generate_urgency_data_defaults_to_the_shipped_maps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # no maps/ here: the old default 'maps/*.json' matched nothing
    res = CliRunner().invoke(app, ["generate-urgency-data", "-o", "urg", "--runs", "1", "--duration", "1"])
    assert res.exit_code == 0, res.output
    assert "1 runs" in res.output and list((tmp_path / "urg").glob("part-*.parquet"))


def test_no_module_finds_data_through_the_source_tree() -> None:
    """Paths that climb out of the package from a module's own position (`Path(__file__).parents[2]`) or start
    in the current folder break in a wheel; coopcli.shipped (importlib.resources) is the way to the shipped data."""
    tricks = re.compile(r"\.parents\[|\.parent\.parent|Path\(\"(maps|models|datasets)\b|\"(maps|models|datasets)/")
    found = []
    for f in sorted((REPO / "coopcli").rglob("*.py")):
        if "shipped" in f.relative_to(REPO / "coopcli").parts:
            continue
        for n, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if tricks.search(code) and "help=" not in code:
                found.append(f"{f.relative_to(REPO)}:{n}: {line.strip()}")
    assert found == []
